"""
compare_trackers: our particle-filter tracker against OpenCV's MIL, KCF and CSRT on the same runs.

Every tracker starts from the same first detection (the detector on the first frame, with the
true first positions as the prior, as the paper sets the landmarks' original positions) and is
scored per beacon against the true centre:
  centre RMS (px)  over frames where the beacon is visible (>= 50 %) and the tracker reports it,
  frames lost      visible frames with no estimate, or one more than radius + 3 px off,
  identity swaps   times a tracker went from on-target to reporting a confident estimate that is
                   more than radius + 3 px off (it locked onto something else: a decoy, the
                   occluder, the other beacon),
  ms/frame         mean wall time of the tracker's per-frame update, per beacon.
Runs: the synthetic sequences (omni_tracker.synthetic_scene) by default, or bags given with
--bag (topics /omni/image_raw and /ground_truth/beacon_pixels).

Usage: compare_trackers [--bag PATH ...] [--sequences experiment occlusion ...] [--trackers ...]
"""
import argparse
import math
import sys
import time

import cv2
import numpy as np

import omni_common.ground_truth
from omni_tracker.appearance import BeaconAppearance
from omni_tracker.beacon_tracking import TRACKING, BeaconTracker
from omni_tracker.detector import BeaconDetector
from omni_tracker.pipeline import default_detector
from omni_tracker.synthetic_scene import BEACON_A_BGR, BEACON_B_BGR, NAMED_SEQUENCES, make_sequence

APPEARANCES = [BeaconAppearance('a', BEACON_A_BGR), BeaconAppearance('b', BEACON_B_BGR)]
OPENCV_TRACKERS = {
    'MIL': lambda: cv2.TrackerMIL_create(),
    'KCF': lambda: cv2.TrackerKCF_create(),
    'CSRT': lambda: cv2.TrackerCSRT_create(),
}


class PfAdapter:
    name = 'PF (ours)'

    def __init__(self, appearance, seed):
        self.tracker = BeaconTracker(appearance, seed=seed)
        self.detector = BeaconDetector([appearance])

    def init(self, image, stamp, u, v, radius):
        self.tracker.initialise(image, stamp, u, v, radius)

    def update(self, image, stamp, prior):
        if self.tracker.state != TRACKING:
            # Our tracker re-acquires from the detector when it declared itself lost.
            det = self.detector.detect(image, priors={self.tracker.appearance.name: prior})
            if self.tracker.appearance.name in det:
                d = det[self.tracker.appearance.name]
                self.tracker.initialise(image, stamp, d.u, d.v, d.radius)
                return d.u, d.v
            return None
        out = self.tracker.update(image, stamp)
        return (out.u, out.v) if out.tracking else None


class OpenCvAdapter:
    def __init__(self, name, factory):
        self.name = name
        self.factory = factory
        self.tracker = None

    def init(self, image, stamp, u, v, radius):
        half = max(radius + 3.0, 6.0)
        self.tracker = self.factory()
        self.tracker.init(image, (int(round(u - half)), int(round(v - half)),
                                  int(round(2 * half)), int(round(2 * half))))

    def update(self, image, stamp, prior):
        ok, box = self.tracker.update(image)
        if not ok:
            return None
        x, y, w, h = box
        # Box centre in pixel-centre coordinates: pixels x .. x+w-1.
        return x + (w - 1) / 2.0, y + (h - 1) / 2.0


def synthetic_frames(name):
    for f in make_sequence(name):
        yield f.image, f.stamp_ns * 1e-9, f.truth


def bag_frames(path):
    """(image, stamp s, truth {name: (u, v, visible)}) from a simulator bag, paired by stamp."""
    return omni_common.ground_truth.bag_frames(path, [a.name for a in APPEARANCES])


def evaluate(frames, tracker_names, seed=0, progress=None, detector=None):
    """
    Run every tracker on one sequence; -> {tracker: {beacon: metrics dict}}.

    ``detector`` makes the shared first detection (default: colour only, for the synthetic runs,
    whose beacons do not follow the beacon map).
    """
    frames = list(frames)
    first_image, first_stamp, first_truth = frames[0]
    detector = detector or BeaconDetector(APPEARANCES)
    priors = {n: t[:2] for n, t in first_truth.items() if np.all(np.isfinite(t[:2]))}
    detections = detector.detect(first_image, priors=priors)
    results = {}
    for tracker_name in tracker_names:
        results[tracker_name] = {}
        for index, appearance in enumerate(APPEARANCES):
            det = detections.get(appearance.name)
            if det is None:
                continue
            adapter = PfAdapter(appearance, seed + index) if tracker_name == 'PF' \
                else OpenCvAdapter(tracker_name, OPENCV_TRACKERS[tracker_name])
            adapter.init(first_image, first_stamp, det.u, det.v, det.radius)
            errors, lost, swaps, times, on_target = [], 0, 0, [], True
            last = (det.u, det.v)
            for image, stamp, truth in frames[1:]:
                start = time.perf_counter()
                estimate = adapter.update(image, stamp, last)
                times.append(time.perf_counter() - start)
                u, v, visible = truth[appearance.name]
                if not (math.isfinite(u) and visible >= 0.5):
                    continue
                tolerance = det.radius + 3.0
                error = math.inf
                if estimate is not None:
                    error = math.hypot(estimate[0] - u, estimate[1] - v)
                if estimate is not None:
                    last = estimate
                if error <= tolerance:
                    errors.append(error)
                    on_target = True
                else:
                    lost += 1
                    if estimate is not None and on_target:
                        swaps += 1
                    on_target = estimate is None and on_target
            results[tracker_name][appearance.name] = {
                'rms': float(np.sqrt(np.mean(np.square(errors)))) if errors else math.nan,
                'lost': lost, 'swaps': swaps,
                'ms': 1000.0 * float(np.mean(times)) if times else math.nan,
                'frames': len(frames) - 1}
            if progress is not None:
                progress.update(1)
    return results


def format_table(all_results):
    lines = ['| run | beacon | tracker | centre RMS (px) | frames lost | identity swaps '
             '| ms/frame |',
             '|---|---|---|---|---|---|---|']
    for run, results in all_results.items():
        for tracker, per_beacon in results.items():
            for beacon, m in per_beacon.items():
                lines.append('| %s | %s | %s | %.3f | %d / %d | %d | %.2f |' % (
                    run, beacon, 'PF (ours)' if tracker == 'PF' else tracker, m['rms'], m['lost'],
                    m['frames'], m['swaps'], m['ms']))
    return '\n'.join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n')[0])
    parser.add_argument('--bag', action='append', default=[],
                        help='simulator bag folder(s) to run on')
    parser.add_argument('--library', nargs='*', default=[],
                        help='simulator bag-library names (omni_sim.bag_library.ensure_bag '
                             'renders them once if missing), e.g. experiment1 stress_decoy')
    parser.add_argument('--sequences', nargs='*', default=None,
                        help='synthetic sequences (default: all when no --bag): %s'
                        % ', '.join(NAMED_SEQUENCES))
    parser.add_argument('--trackers', nargs='*', default=['PF', 'MIL', 'KCF', 'CSRT'])
    args = parser.parse_args(argv)
    unknown = [t for t in args.trackers if t != 'PF' and t not in OPENCV_TRACKERS]
    if unknown:
        print('compare_trackers: unknown tracker(s) %s' % ', '.join(unknown), file=sys.stderr)
        return 2
    sequences = args.sequences if args.sequences is not None else (
        [] if args.bag or args.library else list(NAMED_SEQUENCES))
    bad = [s for s in sequences if s not in NAMED_SEQUENCES]
    if bad:
        print('compare_trackers: unknown sequence(s) %s' % ', '.join(bad), file=sys.stderr)
        return 2
    from tqdm import tqdm
    from omni_common.bag_io import BagError, BagReader
    for path in args.bag:  # a bad path ends here, in one line, before any progress bar
        try:
            BagReader(path).close()
        except BagError as exc:
            print('compare_trackers: cannot use %s' % exc, file=sys.stderr)
            return 1
    bags = [(p, p) for p in args.bag]
    if args.library:
        try:
            from omni_sim.bag_library import LibraryError, ensure_bag
            bags += [('bag:%s' % n, ensure_bag(n)) for n in args.library]
        except (ImportError, LibraryError) as exc:
            print('compare_trackers: cannot get library bags: %s' % exc, file=sys.stderr)
            return 1
    # Bags follow the paper's beacon map: the first detection uses it (no same-hue decoy wins).
    runs = [(s, lambda s=s: synthetic_frames(s), None) for s in sequences] + \
           [(n, lambda p=p: bag_frames(p), default_detector(APPEARANCES)) for n, p in bags]
    all_results = {}
    with tqdm(total=len(runs) * len(args.trackers) * len(APPEARANCES), desc='trackers',
              file=sys.stderr) as bar:
        for name, frames, detector in runs:
            try:
                all_results[name] = evaluate(frames(), args.trackers, progress=bar,
                                             detector=detector)
            except Exception as exc:  # a bad bag must end in one line, not a traceback
                if isinstance(exc, (BagError, OSError, ValueError, IndexError)):
                    bar.close()
                    print('compare_trackers: cannot use %s: %s' % (name, exc), file=sys.stderr)
                    return 1
                raise
    print(format_table(all_results))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
