import numpy as np
import yaml

from omni_common.plain_data import to_plain


def test_numpy_structures_become_safe_yaml():
    data = {'a': np.arange(3), 'b': (np.float32(1.5), np.int64(2), np.bool_(True)),
            3: [np.array([[1.0, 2.0]]), np.str_('x')]}
    plain = to_plain(data)
    assert plain == {'a': [0, 1, 2], 'b': [1.5, 2, True], '3': [[[1.0, 2.0]], 'x']}
    assert yaml.safe_load(yaml.safe_dump(plain)) == plain
    assert type(plain['b'][0]) is float and type(plain['b'][2]) is bool
