"""flake8 (ament settings: 99 columns, the ROS ignore list) and pep257 over the graph tests."""
import os

from ament_flake8.main import main_with_errors
from ament_pep257.main import main as pep257_main
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# The Python outside the packages: these tests and any Python tool in tools/ (today: none).
PATHS = [os.path.join(ROOT, 'test')] + sorted(
    os.path.join(ROOT, 'tools', name) for name in os.listdir(os.path.join(ROOT, 'tools'))
    if name.endswith('.py'))


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=PATHS)
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + \
        '\n'.join(errors)


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = pep257_main(argv=PATHS)
    assert rc == 0, 'Found code style errors / warnings'
