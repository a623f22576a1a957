"""numpy-free copies of data structures, so yaml.safe_dump can write them (no python/ tags)."""
import numpy as np


def to_plain(value):
    """dicts, lists, tuples, arrays and numpy scalars -> plain dict / list / bool / int / float."""
    if isinstance(value, dict):
        return {str(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_plain(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (np.floating, float)):
        return float(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, np.generic):
        return value.item()
    return value
