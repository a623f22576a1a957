"""
bag_eval over a folder of bags: one row per bag and the totals, as Markdown and JSON.

    ros2 run omni_lab bag_eval FOLDER [--jobs N] [--json FILE] [--markdown FILE] [--offline] ...

Every bag under FOLDER (a folder with metadata.yaml, or a lone .mcap file; searched
recursively, in name order) is evaluated by its own bag_eval process with the same options, in
lockstep by default. ``--jobs N`` runs N at once, each live graph in a namespace of its own
(``/bag_eval_<k>``), so the graphs share the DDS domain without a message crossing. A bag that
fails (no ground truth, a node that exited) is a row with its error line; the rest still run.
The totals pool the poses of every bag: availability over all frames with every beacon in
view, the mean error weighted by each bag's matched poses, the worst maximum, the poses
outside the 99 % NEES region. Exit code 0 when every bag ran, 1 when one failed.
"""
import json
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor

# (column, JSON key, format): the table's columns after the bag's name
COLUMNS = (
    ('frames', 'frames', '%d'),
    ('poses', 'poses', '%d'),
    ('availability', 'availability', '%.1f %%'),
    ('mean / max error (cm)', ('position_error_mean_m', 'position_error_max_m'), '%.2f / %.2f'),
    ('heading mean / max (deg)', ('heading_error_mean_deg', 'heading_error_max_deg'),
     '%.2f / %.2f'),
    ('NEES in 99 %', 'nees_coverage', '%.1f %%'),
    ('> 10 cm', 'gross_errors', '%d'),
    ('timed out', 'lockstep_timeouts', '%d'),
)
SCALE = {'availability': 100.0, 'nees_coverage': 100.0, 'position_error_mean_m': 100.0,
         'position_error_max_m': 100.0}


def is_bag(path):
    """Whether ``path`` is one bag: a folder with metadata.yaml, or an .mcap file."""
    return (os.path.isdir(path) and os.path.isfile(os.path.join(path, 'metadata.yaml'))) or (
        os.path.isfile(path) and path.endswith('.mcap'))


def find_bags(folder):
    """Every bag under ``folder``, in path order (a bag's own .mcap files are not bags again)."""
    bags = []
    for root, dirs, files in os.walk(folder, followlinks=True):     # a linked bag is a bag
        dirs.sort()
        if 'metadata.yaml' in files:
            bags.append(root)
            dirs[:] = []            # the bag's own storage files
            continue
        bags += [os.path.join(root, name) for name in sorted(files) if name.endswith('.mcap')]
    return bags


def run_bag(command, bag, options, namespace, out_dir):
    """Evaluate one bag in a bag_eval process of its own; return its row (summary or error)."""
    name = os.path.relpath(bag, options['folder'])
    summary_path = os.path.join(out_dir, '%s.json' % namespace.strip('/'))
    argv = command + [bag, '--json', summary_path, '--quiet', '--overwrite']
    argv += options['passed']
    if not options['offline']:
        argv += ['--namespace', namespace,
                 '--log-dir', os.path.join(out_dir, namespace.strip('/') + '-logs')]
    result = subprocess.run(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if result.returncode != 0 or not os.path.isfile(summary_path):
        lines = [line for line in result.stdout.strip().splitlines() if line.strip()]
        return {'bag': name, 'error': lines[-1] if lines else 'exit code %d' % result.returncode}
    with open(summary_path) as f:
        summary = json.load(f)
    summary['bag'] = name
    return summary


def evaluate_folder(folder, passed, jobs=1, offline=False, progress=True, command=None,
                    bags=None):
    """Run every bag of ``folder`` (``bags``: find_bags' list if known); return (rows, totals)."""
    from tqdm import tqdm
    bags = find_bags(folder) if bags is None else bags
    if not bags:
        raise ValueError('no bags under %s (a bag is a folder with metadata.yaml or an .mcap '
                         'file)' % folder)
    command = command or [sys.executable, '-m', 'omni_lab.bag_eval']
    options = {'folder': folder, 'passed': list(passed), 'offline': offline}
    rows = [None] * len(bags)
    with tempfile.TemporaryDirectory(prefix='fleet_eval-') as out_dir, \
            ThreadPoolExecutor(max_workers=jobs) as pool, \
            tqdm(total=len(bags), desc='bags', unit='bag', disable=not progress) as bar:
        futures = {pool.submit(run_bag, command, bag, options, '/bag_eval_%d' % index,
                               out_dir): index for index, bag in enumerate(bags)}
        for future in futures:
            rows[futures[future]] = future.result()
            bar.update(1)
    return rows, totals(rows)


def totals(rows):
    """Pool the bags that ran: sums, the matched-pose-weighted mean error, the worst maxima."""
    ran = [r for r in rows if 'error' not in r]
    total = {'bags': len(rows), 'failed': len(rows) - len(ran)}
    for key in ('frames', 'poses', 'matched_poses', 'frames_all_beacons_visible', 'gross_errors',
                'lockstep_timeouts'):
        values = [r.get(key) for r in ran if r.get(key) is not None]
        total[key] = int(sum(values)) if values else None
    # each bag's availability counts only its posed frames with every beacon in view
    seen = [(r['frames_all_beacons_visible'], r['availability']) for r in ran
            if r.get('frames_all_beacons_visible') and r.get('availability') is not None]
    visible = sum(n for n, _ in seen)
    total['availability'] = sum(n * a for n, a in seen) / visible if visible else None
    weighted = [(r['matched_poses'], r) for r in ran if r.get('matched_poses')]
    for key in ('position_error_mean_m', 'heading_error_mean_deg', 'nees_coverage'):
        parts = [(n, r[key]) for n, r in weighted if r.get(key) is not None]
        count = sum(n for n, _ in parts)
        total[key] = sum(n * v for n, v in parts) / count if count else None
    for key in ('position_error_max_m', 'heading_error_max_deg'):
        values = [r[key] for _, r in weighted if r.get(key) is not None]
        total[key] = max(values) if values else None
    return total


def _cell(row, key, form):
    keys = key if isinstance(key, tuple) else (key,)
    values = [row.get(k) for k in keys]
    if any(v is None for v in values):
        return '-'
    return form % tuple(v * SCALE.get(k, 1.0) for k, v in zip(keys, values))


def markdown(rows, total):
    """Return the table: a row per bag (its error when it failed), then the totals."""
    header = '| bag | ' + ' | '.join(c for c, _, _ in COLUMNS) + ' |'
    lines = [header, '|' + '---|' * (len(COLUMNS) + 1)]
    for row in rows:
        if 'error' in row:
            error = row['error'].replace('|', '/')
            lines.append('| %s | failed: %s |' % (row['bag'], error) + ' |' * (len(COLUMNS) - 1))
        else:
            lines.append('| %s | ' % row['bag'] + ' | '.join(
                _cell(row, key, form) for _, key, form in COLUMNS) + ' |')
    failed = ', %d failed' % total['failed'] if total['failed'] else ''
    cells = [_cell(total, key, form) for _, key, form in COLUMNS]
    lines.append('| **all %d bags%s** | ' % (total['bags'], failed) + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'
