"""
generate_bags: render the bag library, seeded and reproducible.

  generate_bags --set committed --out bags            # the small committed set + MANIFEST.sha256
  generate_bags --set full --out bags/generated       # the long experiment / stress bags
  generate_bags --bags stress_decoy,experiment2 --out /tmp/b
  generate_bags --check --out bags                    # re-render the committed set, compare
                                                      # content (omni_sim.bag_fingerprint)
  generate_bags --list
  generate_bags --prune-cache                         # drop cached bags of older generators
  generate_bags --warm-cache --jobs 2                 # render the test/demo cache, in parallel
  generate_bags --bags experiment2 --out /tmp/b --preview /tmp/previews
  generate_bags --bags experiment1,experiment2 --fingerprint DIR
                                                      # DIR/<bag>.npz of the cached bags (pins)

Reproducible means the same content within tolerances far below any real change (another CPU
may round a float's last bit differently), see omni_sim.bag_fingerprint; MANIFEST.sha256 only
guards the committed files' integrity. Existing bags are never replaced unless --overwrite is
given. Errors are one line on stderr and
a non-zero exit status.
"""
import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

from omni_common.bag_io import BagError
from omni_sim import bag_library
from omni_sim.bag_fingerprint import summary_line
from omni_sim.bag_library import COMMITTED, FULL, INTEGRITY, LibraryError, WARM, bag_names


def _parser():
    parser = argparse.ArgumentParser(prog='generate_bags',
                                     description=__doc__.strip().split('\n')[0])
    choice = parser.add_mutually_exclusive_group()
    choice.add_argument('--set', choices=['committed', 'full', 'integrity', 'all'],
                        help='which named set to render')
    choice.add_argument('--bags', help='comma-separated bag names (see --list)')
    choice.add_argument('--list', action='store_true', help='list the bags and exit')
    choice.add_argument('--prune-cache', action='store_true',
                        help='delete bags/generated/<hash> folders of older generator versions')
    choice.add_argument('--warm-cache', action='store_true',
                        help='render the bags the tests and the demo use into '
                        'bags/generated/<hash> unless already there')
    parser.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                        help='bags rendered at once by --warm-cache (default: one per core)')
    parser.add_argument('--out', help='output folder (default: bags/ for committed, '
                        'bags/generated for full)')
    parser.add_argument('--scene', help='scene YAML (default: the paper room)')
    parser.add_argument('--overwrite', action='store_true', help='replace existing bags')
    parser.add_argument('--check', action='store_true',
                        help='re-render the bags listed in <out>/MANIFEST.sha256 into a temporary '
                        'folder and compare their content with <out>/<bag> (exit 1 naming what '
                        'differs)')
    parser.add_argument('--fingerprint', metavar='DIR',
                        help='write DIR/<bag>.npz, the content fingerprint (omni_sim.'
                        'bag_fingerprint) of each named bag in the cache (rendered if missing), '
                        'instead of rendering into --out')
    parser.add_argument('--preview', metavar='DIR',
                        help='also write DIR/<bag>.png: the path in the room and sample frames')
    parser.add_argument('--no-progress', action='store_true', help='no progress bars')
    return parser


def _names(args):
    if args.bags:
        names = [n.strip() for n in args.bags.split(',') if n.strip()]
        unknown = [n for n in names if n not in bag_names()]
        if unknown:
            raise LibraryError('unknown bag(s) %s; known: %s'
                               % (', '.join(unknown), ', '.join(bag_names())))
        return names
    return {'committed': list(COMMITTED), 'full': list(FULL), 'integrity': list(INTEGRITY),
            'all': list(COMMITTED + FULL + INTEGRITY),
            None: list(COMMITTED)}[args.set]


def _default_out(args):
    root = bag_library.bags_root()
    return root / 'generated' if args.set in ('full', 'integrity', 'all') else root


def _is_library_bag(path):
    """Only a folder holding metadata.yaml + truth.yaml and no sub-folders may be replaced."""
    return (path.is_dir() and (path / 'metadata.yaml').is_file()
            and (path / bag_library.TRUTH_FILE).is_file()
            and not any(entry.is_dir() for entry in path.iterdir()))


def generate(names, out, scene=None, overwrite=False, progress=True):
    """Render ``names`` into ``out``; returns {name: verify summary}."""
    out = Path(out)
    if not out.is_dir():
        raise LibraryError('output folder %s does not exist' % out)
    existing = [n for n in names if (out / n).exists()]
    if existing and not overwrite:
        raise LibraryError('%s already exist(s) in %s; not overwriting (pass --overwrite)'
                           % (', '.join(existing), out))
    foreign = [n for n in existing if not _is_library_bag(out / n)]
    if foreign:
        raise LibraryError('%s in %s is not a bag this tool wrote (no truth.yaml, or it holds '
                           'folders); refusing to replace it' % (', '.join(foreign), out))
    summaries = {}
    for name in names:
        target = out / name
        # Render beside the target first: a failed run never leaves a half bag in its place.
        staging = Path(tempfile.mkdtemp(prefix='.%s.' % name, dir=out))
        try:
            bag_library.generate_bag(name, staging / name, scene, progress)
            summaries[name] = bag_library.verify_bag(staging / name)
            if target.exists():
                shutil.rmtree(target)
            (staging / name).rename(target)
            summaries[name]['path'] = str(target)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    return summaries


def check(out, scene=None, progress=True):
    """
    Re-render the manifest's bags in a temporary folder and compare them with ``out`` by content.

    Returns one-line differences, each prefixed by the bag name (empty: all reproduce).
    """
    from omni_sim.bag_fingerprint import compare_bags
    out = Path(out)
    names = sorted({rel.split('/')[0] for rel in bag_library.read_manifest(out)})
    missing = [n for n in names if not (out / n).is_dir()]
    if missing:
        raise LibraryError('%s listed in %s but missing in %s'
                           % (', '.join(missing), bag_library.MANIFEST_FILE, out))
    differences = []
    with tempfile.TemporaryDirectory(prefix='omni-bag-check-') as scratch:
        generate(names, scratch, scene, progress=progress)
        for name in names:
            differences += ['%s: %s' % (name, d)
                            for d in compare_bags(out / name, Path(scratch) / name)]
    return differences


def write_fingerprints(names, folder, scene=None, progress=True):
    """Fingerprint the cached bags ``names`` into ``folder``/<name>.npz; [(name, path)]."""
    from omni_sim.bag_fingerprint import bag_fingerprint, save_fingerprint
    folder = Path(folder)
    if not folder.is_dir():
        raise LibraryError('fingerprint folder %s does not exist' % folder)
    written = []
    for name in names:
        target = folder / (name + '.npz')
        save_fingerprint(target, bag_fingerprint(bag_library.ensure_bag(name, scene, progress)))
        written.append((name, target))
    return written


def _ensure_quietly(name):
    return name, bag_library.ensure_bag(name, progress=False)


def warm_cache(jobs, progress=True):
    """ensure_bag for every bag the tests use, ``jobs`` at a time (one core each)."""
    from concurrent.futures import ProcessPoolExecutor
    from tqdm import tqdm
    missing = [n for n in WARM if not bag_library.is_cached(n)]
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool, \
            tqdm(total=len(missing), unit='bag', desc='warm cache', disable=not progress) as bar:
        for name, path in pool.map(_ensure_quietly, missing):
            bar.update(1)
            bar.write('%-24s %s' % (name, path))
    return missing


def main(argv=None):
    args = _parser().parse_args(argv)
    try:
        if args.warm_cache:
            rendered = warm_cache(args.jobs, not args.no_progress)
            print('bag cache ready (%d rendered, %d already there)'
                  % (len(rendered), len(FULL) - len(rendered)))
            return 0
        if args.list:
            for name in bag_names():
                print('%-24s %s' % (name, 'committed' if name in COMMITTED else 'on demand'))
            return 0
        if args.prune_cache:
            for path in bag_library.prune_cache(args.scene):
                print('removed %s' % path)
            return 0
        progress = not args.no_progress
        if args.fingerprint:
            for name, path in write_fingerprints(_names(args), args.fingerprint, args.scene,
                                                 progress):
                print('%-24s %s' % (name, path))
            return 0
        out = Path(args.out) if args.out else _default_out(args)
        if args.check:
            differing = check(out, args.scene, progress)
            if differing:
                print('generate_bags: re-rendered bags differ from %s: %s'
                      % (out, summary_line(differing)), file=sys.stderr)
                return 1
            print('all bags in %s reproduce (same content within omni_sim.bag_fingerprint\'s '
                  'tolerances)' % out)
            return 0
        names = _names(args)
        summaries = generate(names, out, args.scene, args.overwrite, progress)
        if args.set == 'committed' or (args.set is None and not args.bags):
            bag_library.write_manifest(out, bag_library.bag_hashes(out, names))
        for name, summary in summaries.items():
            print('%-24s %7.1f MB  %s' % (name, summary['bytes'] / 1e6, summary['path']))
        if args.preview:
            from omni_sim.preview import preview_bag
            Path(args.preview).mkdir(parents=True, exist_ok=True)
            for name in names:
                print('preview: %s'
                      % preview_bag(out / name, Path(args.preview) / (name + '.png')))
        return 0
    except (LibraryError, bag_library.SceneError, BagError, OSError) as exc:
        print('generate_bags: %s' % exc, file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('generate_bags: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
