"""
Bag fingerprints and content comparison: reproducibility that survives another CPU.

Re-rendering a bag on another machine gives the same content but not always the same bytes: a
libm or SIMD path may round a float's last bit differently, which moves an anti-aliased edge
pixel by a few grey levels or a ground-truth float by 1e-14. So "the generator's output did not
change" is judged by content, with tolerances far below any real change:

- stamps, integers, strings and message counts: exactly;
- floats (ground truth, poses, beacon pixels, truth.yaml): within ``FLOAT_TOL`` absolute or
  relative, NaN equal to NaN;
- images, pixel by pixel (``compare_bags``, both bags at hand): at most ``PIXEL_SHARE`` of an
  image's pixel-channels may differ, by at most ``PIXEL_LEVELS`` grey levels;
- images, by fingerprint (``bag_fingerprint``, only a small file at hand): per frame the
  16x16 block means of each channel (``THUMB_TOL``), and per channel the image mean and four
  correlations with fixed +-1 patterns (``SIGNATURE_TOL``; these see a re-seeded sensor noise,
  which block means average away). A pixel differing by a few levels moves none of them beyond
  its tolerance, so the share of differing pixels is bounded implicitly.

A fingerprint is plain data (``save_fingerprint`` writes ``.npz`` without pickle, truth as YAML
text inside); ``compare_fingerprints`` / ``compare_bags`` return a list of one-line differences,
empty when the content matches. This module only reads bags: it is not part of the generator
hash.
"""
import array
from pathlib import Path

import numpy as np
import yaml

FLOAT_TOL = 1e-9
PIXEL_LEVELS = 8            # grey levels a pixel-channel may move ...
PIXEL_SHARE = 1e-4          # ... on at most this share of an image's pixel-channels
THUMB_BLOCKS = 16           # thumbnail: THUMB_BLOCKS x THUMB_BLOCKS block means per channel
THUMB_SCALE = 256           # thumbnails stored as uint16 fixed point (1/256 grey level)
THUMB_TOL = 0.1             # grey levels, per block mean (50x50 px blocks at 800x800)
SIGNATURE_TOL = 1e-3        # grey levels, per channel: image mean and pattern correlations
SIGNATURE_PATTERNS = 4
FORMAT = 1

_PATTERNS = {}


class FingerprintError(Exception):
    """A fingerprint file cannot be read or is malformed; the message is one line."""


# ------------------------------------------------------------------------------ flattening
def _flatten(value, floats, ints, texts, skip=()):
    """Append a message's fields to floats / ints / texts, depth first in declaration order."""
    if hasattr(value, 'get_fields_and_field_types'):
        for name in value.get_fields_and_field_types():
            if name not in skip:
                _flatten(getattr(value, name), floats, ints, texts)
    elif isinstance(value, bool):
        ints.append(int(value))
    elif isinstance(value, int):
        ints.append(value)
    elif isinstance(value, float):
        floats.append(value)
    elif isinstance(value, str):
        texts.append(value)
    elif isinstance(value, (bytes, bytearray)):
        texts.append(bytes(value).hex())
    elif isinstance(value, (list, tuple)) and not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        ints.append(len(value))
        for item in value:
            _flatten(item, floats, ints, texts)
    elif isinstance(value, (list, tuple, np.ndarray, array.array)):
        values = np.asarray(value)
        ints.append(values.size)
        (floats if values.dtype.kind == 'f' else ints).extend(values.ravel().tolist())
    else:
        texts.append(repr(value))


def _is_image(msg):
    return all(hasattr(msg, f) for f in ('encoding', 'height', 'width', 'step', 'data'))


def _fields(msg):
    """Return (floats, ints, texts) of a message; an image's pixel data is left out."""
    floats, ints, texts = [], [], []
    _flatten(msg, floats, ints, texts, skip=('data',) if _is_image(msg) else ())
    return np.asarray(floats, dtype=np.float64), np.asarray(ints, dtype=np.int64), texts


def _pixels(msg):
    from omni_common.image_codec import image_to_bgr
    if msg.encoding in ('bgr8', 'rgb8', 'mono8'):
        image = image_to_bgr(msg)
    else:
        image = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(msg.height, -1)
    return image.reshape(image.shape[0], image.shape[1], -1)


# ------------------------------------------------------------------------------ image summaries
def _edges(size):
    return np.linspace(0, size, THUMB_BLOCKS + 1).round().astype(int)


def thumbnail(image):
    """Block means (THUMB_BLOCKS x THUMB_BLOCKS x channels), in grey levels (float64)."""
    height, width = image.shape[:2]
    if height < THUMB_BLOCKS or width < THUMB_BLOCKS:
        raise ValueError('image %dx%d is smaller than the thumbnail' % (width, height))
    rows, cols = _edges(height), _edges(width)
    sums = np.add.reduceat(np.add.reduceat(image.astype(np.float64), rows[:-1], axis=0),
                           cols[:-1], axis=1)
    area = np.outer(np.diff(rows), np.diff(cols))[..., None]
    return sums / area


def _patterns(height, width):
    key = (height, width)
    if key not in _PATTERNS:
        rng = np.random.default_rng(20240917)
        _PATTERNS[key] = (rng.integers(0, 2, (SIGNATURE_PATTERNS, height * width)) * 2 - 1) \
            .astype(np.float64)
    return _PATTERNS[key]


def signature(image):
    """Per channel: the mean, then the mean of the image times each fixed +-1 pattern."""
    height, width = image.shape[:2]
    flat = image.reshape(height * width, -1).astype(np.float64)
    weights = np.vstack([np.ones((1, height * width)), _patterns(height, width)])
    # integer-valued sums, exact in float64: the same image gives the same bits anywhere
    return (weights @ flat) / (height * width)


# ------------------------------------------------------------------------------ fingerprints
def fingerprint_messages(messages, truth=None, images=True):
    """
    Fingerprint decoded messages ``(topic, log stamp ns, msg)`` plus the bag's truth mapping.

    Returns {'truth': truth, 'topics': {topic: arrays}} with per topic: ``stamps`` (int64),
    ``floats`` / ``ints`` (concatenated over messages) with ``float_counts`` / ``int_counts``,
    ``texts`` (one string per message), and for images ``thumbs`` (uint16 fixed point,
    1/THUMB_SCALE grey level) and ``signatures`` (float64, messages x patterns+1 x channels)
    unless ``images`` is false.
    """
    collected = {}
    for topic, stamp, msg in messages:
        entry = collected.setdefault(topic, {'stamps': [], 'floats': [], 'ints': [],
                                             'texts': [], 'thumbs': [], 'signatures': []})
        floats, ints, texts = _fields(msg)
        entry['stamps'].append(int(stamp))
        entry['floats'].append(floats)
        entry['ints'].append(ints)
        entry['texts'].append('\x1f'.join(texts))
        if images and _is_image(msg):
            image = _pixels(msg)
            entry['thumbs'].append(np.round(thumbnail(image) * THUMB_SCALE).astype(np.uint16))
            entry['signatures'].append(signature(image))
    topics = {}
    for topic, entry in collected.items():
        arrays = {
            'stamps': np.asarray(entry['stamps'], dtype=np.int64),
            'floats': np.concatenate(entry['floats']).astype(np.float64),
            'float_counts': np.asarray([f.size for f in entry['floats']], dtype=np.int64),
            'ints': np.concatenate(entry['ints']).astype(np.int64),
            'int_counts': np.asarray([i.size for i in entry['ints']], dtype=np.int64),
            'texts': np.asarray(entry['texts'], dtype=str),
        }
        if entry['thumbs']:
            if len(entry['thumbs']) != len(entry['stamps']) or \
                    len({t.shape for t in entry['thumbs']}) != 1:
                raise ValueError('%s mixes images of several sizes with other messages' % topic)
            arrays['thumbs'] = np.stack(entry['thumbs'])
            arrays['signatures'] = np.stack(entry['signatures'])
        topics[topic] = arrays
    return {'truth': truth, 'topics': topics}


def restrict(fingerprint, stamps, truth=None):
    """
    Keep only the messages whose log stamp is in ``stamps`` (e.g. a committed excerpt's frames).

    The truth is replaced by ``truth``: an excerpt's truth.yaml is not its full run's.
    """
    keep_stamps = set(int(s) for s in stamps)
    topics = {}
    for topic, arrays in fingerprint['topics'].items():
        keep = np.asarray([int(s) in keep_stamps for s in arrays['stamps']], dtype=bool)
        out = {}
        for values, counts in (('floats', 'float_counts'), ('ints', 'int_counts')):
            parts = _split(arrays[values], arrays[counts])
            kept = [p for p, k in zip(parts, keep) if k]
            out[values] = np.concatenate(kept) if kept else arrays[values][:0]
            out[counts] = arrays[counts][keep]
        for key in ('stamps', 'texts', 'thumbs', 'signatures'):
            if key in arrays:
                out[key] = arrays[key][keep]
        topics[topic] = out
    return {'truth': truth, 'topics': topics}


def bag_fingerprint(path):
    """Fingerprint the bag directory ``path`` (all topics plus its truth.yaml, if any)."""
    from omni_common.bag_io import BagReader
    from omni_common.safe_files import load_yaml_file
    path = Path(path)
    truth = load_yaml_file(path / 'truth.yaml') if (path / 'truth.yaml').is_file() else None
    with BagReader(path) as reader:
        return fingerprint_messages(reader.decoded(), truth)


def save_fingerprint(path, fingerprint):
    """Write a fingerprint as a compressed .npz (no pickle): arrays plus truth as YAML text."""
    topics = sorted(fingerprint['topics'])
    arrays = {'format': np.asarray(FORMAT), 'topics': np.asarray(topics, dtype=str),
              'truth_yaml': np.asarray(yaml.safe_dump(fingerprint['truth'], sort_keys=True))}
    for index, topic in enumerate(topics):
        for key, values in fingerprint['topics'][topic].items():
            arrays['%d.%s' % (index, key)] = values
    with open(path, 'wb') as stream:
        np.savez_compressed(stream, **arrays)


def load_fingerprint(path):
    """Read a fingerprint written by save_fingerprint; FingerprintError (one line) if invalid."""
    try:
        with np.load(path, allow_pickle=False) as data:
            stored = {key: data[key] for key in data.files}
    except (OSError, ValueError, EOFError) as exc:
        raise FingerprintError('cannot read fingerprint %s: %s' % (path, exc)) from None
    try:
        if int(stored.pop('format')) != FORMAT:
            raise FingerprintError('%s: fingerprint format is not %d' % (path, FORMAT))
        truth = yaml.safe_load(str(stored.pop('truth_yaml')))
        topics = {str(t): {} for t in stored.pop('topics')}
        names = list(topics)
        for key, values in stored.items():
            index, field = key.split('.', 1)
            topics[names[int(index)]][field] = values
    except (KeyError, ValueError, IndexError, yaml.YAMLError) as exc:
        raise FingerprintError('%s is not a bag fingerprint: %s' % (path, exc)) from None
    required = {'stamps', 'floats', 'float_counts', 'ints', 'int_counts', 'texts'}
    for topic, arrays in topics.items():
        missing = required - set(arrays)
        if missing:
            raise FingerprintError('%s: topic %s lacks %s' % (path, topic, sorted(missing)))
    return {'truth': truth, 'topics': topics}


# ------------------------------------------------------------------------------ comparison
def _close(expected, actual):
    """Return the elementwise verdict for float arrays: FLOAT_TOL absolute or relative."""
    expected, actual = np.asarray(expected, float), np.asarray(actual, float)
    scale = np.maximum(1.0, np.maximum(np.abs(expected), np.abs(actual)))
    with np.errstate(invalid='ignore'):
        close = np.abs(expected - actual) <= FLOAT_TOL * scale
    return close | (np.isnan(expected) & np.isnan(actual)) | (expected == actual)


def compare_plain(expected, actual, where='truth'):
    """Differences between two YAML-like structures: floats within FLOAT_TOL, the rest exact."""
    if isinstance(expected, dict) and isinstance(actual, dict):
        out = []
        for key in sorted(set(expected) | set(actual), key=str):
            if key not in expected or key not in actual:
                side = 'expected' if key in expected else 'actual'
                out.append('%s.%s only in the %s' % (where, key, side))
            else:
                out.extend(compare_plain(expected[key], actual[key], '%s.%s' % (where, key)))
        return out
    if isinstance(expected, list) and isinstance(actual, list):
        if len(expected) != len(actual):
            return ['%s has %d entries, expected %d' % (where, len(actual), len(expected))]
        out = []
        for index, (e, a) in enumerate(zip(expected, actual)):
            out.extend(compare_plain(e, a, '%s[%d]' % (where, index)))
        return out
    numbers = (int, float)
    if isinstance(expected, float) or isinstance(actual, float):
        if isinstance(expected, numbers) and isinstance(actual, numbers) \
                and not isinstance(expected, bool) and not isinstance(actual, bool) \
                and bool(_close(expected, actual)):
            return []
    elif type(expected) is type(actual) and expected == actual:
        return []
    return ['%s is %r, expected %r' % (where, actual, expected)]


def _split(values, counts):
    return np.split(np.asarray(values), np.cumsum(counts)[:-1]) if len(counts) else []


def _compare_topic(topic, expected, actual):
    out = []
    e_stamps, a_stamps = expected['stamps'], actual['stamps']
    if len(e_stamps) != len(a_stamps):
        return ['%s has %d messages, expected %d' % (topic, len(a_stamps), len(e_stamps))]
    moved = np.flatnonzero(e_stamps != a_stamps)
    if moved.size:
        return ['%s message %d has stamp %d, expected %d (%d stamps differ)'
                % (topic, moved[0], a_stamps[moved[0]], e_stamps[moved[0]], moved.size)]
    e_floats = _split(expected['floats'], expected['float_counts'])
    a_floats = _split(actual['floats'], actual['float_counts'])
    e_ints = _split(expected['ints'], expected['int_counts'])
    a_ints = _split(actual['ints'], actual['int_counts'])
    for index, stamp in enumerate(e_stamps):
        what = '%s message %d (stamp %d)' % (topic, index, stamp)
        if str(expected['texts'][index]) != str(actual['texts'][index]):
            out.append('%s: strings %r, expected %r' % (
                what, str(actual['texts'][index]).split('\x1f'),
                str(expected['texts'][index]).split('\x1f')))
        if e_ints[index].shape != a_ints[index].shape or \
                np.any(e_ints[index] != a_ints[index]):
            out.append('%s: integer fields %s, expected %s' % (
                what, a_ints[index].tolist()[:12], e_ints[index].tolist()[:12]))
        if e_floats[index].shape != a_floats[index].shape:
            out.append('%s: %d float fields, expected %d'
                       % (what, a_floats[index].size, e_floats[index].size))
        else:
            bad = np.flatnonzero(~_close(e_floats[index], a_floats[index]))
            if bad.size:
                out.append('%s: float field %d is %r, expected %r (%d fields beyond %g)' % (
                    what, bad[0], float(a_floats[index][bad[0]]),
                    float(e_floats[index][bad[0]]), bad.size, FLOAT_TOL))
    if ('thumbs' in expected) != ('thumbs' in actual):
        out.append('%s: images in only one of the bags' % topic)
    elif 'thumbs' in expected:
        out.extend(_compare_images(topic, expected, actual))
    return out


def _compare_images(topic, expected, actual):
    out = []
    if expected['thumbs'].shape != actual['thumbs'].shape:
        return ['%s: thumbnails of shape %s, expected %s'
                % (topic, actual['thumbs'].shape, expected['thumbs'].shape)]
    thumbs = np.abs(expected['thumbs'].astype(np.int64)
                    - actual['thumbs'].astype(np.int64)) / THUMB_SCALE
    signatures = np.abs(expected['signatures'] - actual['signatures'])
    for index, stamp in enumerate(expected['stamps']):
        worst = float(thumbs[index].max())
        if worst > THUMB_TOL:
            block = np.unravel_index(np.argmax(thumbs[index]), thumbs[index].shape)
            out.append('%s image %d (stamp %d): block mean (row %d, col %d, channel %d) moved '
                       'by %.3f grey levels (tolerance %g; %d blocks beyond)'
                       % (topic, index, stamp, block[0], block[1], block[2], worst, THUMB_TOL,
                          int(np.sum(thumbs[index] > THUMB_TOL))))
        elif float(signatures[index].max()) > SIGNATURE_TOL:
            out.append('%s image %d (stamp %d): image mean / noise signature moved by %.2g grey '
                       'levels (tolerance %g): the noise or the whole image changed'
                       % (topic, index, stamp, float(signatures[index].max()), SIGNATURE_TOL))
    return out


def compare_fingerprints(expected, actual):
    """List of one-line differences between two fingerprints (empty: same content)."""
    out = []
    if expected.get('truth') is not None or actual.get('truth') is not None:
        out.extend(compare_plain(expected.get('truth'), actual.get('truth'), 'truth.yaml'))
    e_topics, a_topics = expected['topics'], actual['topics']
    for topic in sorted(set(e_topics) | set(a_topics)):
        if topic not in a_topics:
            out.append('topic %s is missing' % topic)
        elif topic not in e_topics:
            out.append('unexpected topic %s' % topic)
        else:
            out.extend(_compare_topic(topic, e_topics[topic], a_topics[topic]))
    return out


def compare_images(expected, actual):
    """Return a one-line difference of two pixel arrays, or None (within PIXEL_LEVELS/SHARE)."""
    if expected.shape != actual.shape:
        return 'shape %s, expected %s' % (actual.shape, expected.shape)
    diff = np.abs(expected.astype(np.int16) - actual.astype(np.int16))
    changed = int(np.count_nonzero(diff))
    if changed == 0:
        return None
    worst = int(diff.max())
    if worst > PIXEL_LEVELS or changed > PIXEL_SHARE * diff.size:
        return ('%d of %d pixel-channels differ, by up to %d grey levels (allowed: %d by up to '
                '%d)' % (changed, diff.size, worst, int(PIXEL_SHARE * diff.size), PIXEL_LEVELS))
    return None


def compare_message_lists(expected, actual):
    """
    Compare two decoded bags given as lists of (topic, stamp, msg): pixel by pixel for images.

    Everything but the pixels goes through the fingerprint comparison (stamps, fields, truth are
    not part of this: see compare_bags).
    """
    out = compare_fingerprints(fingerprint_messages(expected, images=False),
                               fingerprint_messages(actual, images=False))
    pairs = {}
    for side, messages in enumerate((expected, actual)):
        for topic, stamp, msg in messages:
            if _is_image(msg):
                pairs.setdefault((topic, stamp), [None, None])[side] = msg
    for (topic, stamp), (e_msg, a_msg) in sorted(pairs.items()):
        if e_msg is not None and a_msg is not None:
            problem = compare_images(_pixels(e_msg), _pixels(a_msg))
            if problem:
                out.append('%s image at stamp %d: %s' % (topic, stamp, problem))
    return out


def _decoded(path):
    from omni_common.bag_io import BagReader
    with BagReader(path) as reader:
        return list(reader.decoded())


def compare_bags(expected_path, actual_path):
    """
    Compare two bag directories by content; list of one-line differences (empty: the same).

    Images pixel by pixel (PIXEL_LEVELS / PIXEL_SHARE), every other field and truth.yaml as in
    compare_fingerprints. Reads both bags into memory: meant for the small committed bags.
    """
    from omni_common.safe_files import load_yaml_file
    out = []
    truths = [load_yaml_file(Path(p) / 'truth.yaml') if (Path(p) / 'truth.yaml').is_file()
              else None for p in (expected_path, actual_path)]
    if truths != [None, None]:
        out.extend(compare_plain(truths[0], truths[1], 'truth.yaml'))
    return out + compare_message_lists(_decoded(expected_path), _decoded(actual_path))


def summary_line(differences, limit=3):
    """Join differences into one line: the first ``limit`` and how many more."""
    head = '; '.join(differences[:limit])
    more = len(differences) - limit
    return head + (' (+%d more)' % more if more > 0 else '')
