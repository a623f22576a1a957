"""
Score the detector + trackers pipeline on a simulator bag against /ground_truth/beacon_pixels.

Per beacon, over the frames that carry an image:
  centre RMS / max (px)  frames where the beacon is >= ``visible_min`` visible and tracked on
                         target,
  frames lost            visible frames without a track (occluded frames are not counted),
  identity swaps         times a track went from on target to confidently elsewhere (more than
                         radius + ``swap_margin`` px off: a decoy, the occluder, the other beacon),
  occlusion events       for every stretch where the beacon is less than ``hidden_below`` visible:
                         frames from its start until the tracker said lost, and frames from the
                         beacon's return (>= ``visible_min``) until it was tracked again.
No rclpy here (the bag is read with omni_common.bag_io).
"""
import math
from dataclasses import dataclass, field

import numpy as np

from omni_common.ground_truth import bag_frames
from omni_tracker.pipeline import track_frames


@dataclass
class BeaconScore:
    name: str
    frames: int
    visible_frames: int
    rms: float
    max_error: float
    lost: int
    swaps: int
    # one letter per frame: t(racking) l(ost) w(aiting)
    states: str
    occlusions: list = field(default_factory=list)  # (frames to 'lost', frames to re-acquire)

    def row(self, bag):
        occl = ' '.join('%s/%s' % (_fmt(a), _fmt(b)) for a, b in self.occlusions) or '-'
        return '| %s | %s | %d | %.3f | %.3f | %d | %d | %s |' % (
            bag, self.name, self.visible_frames, self.rms, self.max_error, self.lost,
            self.swaps, occl)


def _fmt(value):
    return '-' if value is None else str(value)


def score(outputs, truths, visible_min=0.5, hidden_below=0.05, swap_margin=3.0):
    """Score outputs, per frame {name: TrackOutput}, against truths, {name: (u, v, visible)}."""
    scores = {}
    for name in truths[0]:
        errors, lost, swaps, on_target, states = [], 0, 0, True, []
        visible = np.array([t[name][2] if math.isfinite(t[name][0]) else 0.0 for t in truths])
        for out, truth in zip(outputs, truths):
            o = out[name]
            states.append(o.state[0])
            u, v, vis = truth[name]
            if not (math.isfinite(u) and vis >= visible_min):
                continue
            if not o.tracking:
                lost += 1
                continue
            error = math.hypot(o.u - u, o.v - v)
            if error <= o.radius + swap_margin:
                errors.append(error)
                on_target = True
            else:
                swaps += on_target
                on_target = False
        occlusions = []
        hidden = visible < hidden_below
        k = 0
        while k < len(hidden):
            if not hidden[k] or (k > 0 and hidden[k - 1]):
                k += 1
                continue
            start = k
            while k < len(hidden) and visible[k] < visible_min:
                k += 1
            back = k
            declared = next((j - start for j in range(start, back) if states[j] != 't'), None)
            if back < len(hidden):
                reacquired = next((j - back for j in range(back, len(states)) if states[j] == 't'),
                                  None)
            else:
                reacquired = None
            occlusions.append((declared, reacquired))
        scores[name] = BeaconScore(
            name=name, frames=len(truths), visible_frames=int(np.sum(visible >= visible_min)),
            rms=float(np.sqrt(np.mean(np.square(errors)))) if errors else math.nan,
            max_error=float(np.max(errors)) if errors else math.nan, lost=lost, swaps=int(swaps),
            states=''.join(states), occlusions=occlusions)
    return scores


def evaluate_bag(path, appearances, seed=0, detector=None, progress=False, **score_options):
    """
    Run omni_tracker.pipeline.track_frames over a bag and score it -> {name: BeaconScore}.

    Frames are streamed (a full run decoded at once would take over half a GB).
    """
    from tqdm import tqdm
    truths = []

    def images():
        for image, stamp, truth in tqdm(bag_frames(path, [a.name for a in appearances]),
                                        desc='frames',
                                        unit='frame', disable=not progress, leave=False):
            truths.append(truth)
            yield image, stamp

    outputs = list(track_frames(images(), appearances, seed=seed, detector=detector))
    if not outputs:
        raise ValueError('%s has no images with beacon truth' % path)
    return score(outputs, truths, **score_options)


TABLE_HEADER = ('| bag | beacon | visible frames | centre RMS (px) | max (px) | frames lost | '
                'identity swaps | occlusions: frames to lost / to re-acquired |\n'
                '|---|---|---|---|---|---|---|---|')


def main(argv=None):
    """evaluate_tracking BAG_OR_LIBRARY_NAME ...: the pipeline's figures per bag, as a table."""
    import argparse
    import os
    import sys
    from omni_lab.compare_trackers import APPEARANCES
    parser = argparse.ArgumentParser(description='score detector + trackers on simulator bags')
    parser.add_argument('bags', nargs='+', help='bag folders or omni_sim.bag_library names')
    args = parser.parse_args(argv)
    rows = [TABLE_HEADER]
    for bag in args.bags:
        try:
            if os.path.isdir(bag):
                path, label = bag, os.path.basename(os.path.normpath(bag))
            else:
                from omni_sim.bag_library import ensure_bag
                path, label = ensure_bag(bag), bag
            scores = evaluate_bag(path, APPEARANCES, progress=True)
        except Exception as exc:   # one line for the user, not a traceback
            from omni_common.bag_io import BagError
            try:
                from omni_sim.bag_library import LibraryError
            except ImportError:
                LibraryError = BagError
            if isinstance(exc, (BagError, LibraryError, OSError, ValueError)):
                print('evaluate_tracking: cannot use %s: %s' % (bag, exc), file=sys.stderr)
                return 1
            raise
        rows += [s.row(label) for s in scores.values()]
    print('\n'.join(rows))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
