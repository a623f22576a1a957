"""
Throughput of the live perception graph (issue 13.3), as a pytest-benchmark benchmark.

Inside ``make test`` a quick variant runs: the committed 10-frame occlusion excerpt, in lockstep
and at 30 Hz, machine as it is, multi-process and single-process graph. ``make bench``
(``--benchmark-only``) runs the full set: the 320-frame experiment 1 in lockstep and at 10, 30
and 60 Hz (and 120 Hz for the single process), idle and with a CPU hog on one core, for both
graphs. The tables (frames kept per node, latency, CPU per frame per node) are printed;
README.md's "Throughput" section holds a measured set. Nothing here asserts a speed: only that
lockstep kept every frame, gave poses, the same idle and loaded and in one process or several,
and that every node reported its counters (how many frames a real-time run keeps depends on
the machine's load: a measurement, never an assert).
"""
from pathlib import Path

from omni_lab.throughput import markdown_tables, measure

BAGS = Path(__file__).resolve().parents[1] / 'bags'


def test_bench_throughput_of_the_perception_graph(benchmark, request, capsys, tmp_path):
    full = bool(request.config.getoption('benchmark_only', False))
    if full:
        from omni_sim.bag_library import ensure_bag
        bag = ensure_bag('experiment1', progress=False)
        rates, loads, single_rates = (10, 30, 60), ('idle', 'hog'), (120,)
    else:
        bag, rates, loads = str(BAGS / 'stress_occlusion_short'), (30,), ('idle',)
        single_rates = ()
    results = benchmark.pedantic(measure, args=(bag, rates, loads, str(tmp_path)),
                                 kwargs={'progress': lambda line: None,
                                         'graphs': ('multi', 'single'),
                                         'single_rates': single_rates},
                                 rounds=1, iterations=1)
    with capsys.disabled():
        print('\n' + markdown_tables(results))
    # lockstep: the same poses whatever the load, in one process or several
    assert len({r['poses_sha256'] for r in results if r['mode'] == 'lockstep'}) == 1
    for result in results:
        # every node reported its counters over the run
        assert all(n['received'] >= 0 for n in result['nodes'].values()), result
        if result['mode'] == 'lockstep':
            assert result['poses'] > 0, result
            assert result['lockstep_timeouts'] == 0, result
            assert all(n['received'] == result['frames'] for n in result['nodes'].values()
                       if 'received' in n), result
        # real time: what a loaded machine keeps is the measurement, not a pass/fail
