"""The colcon workspace as a Jazzy user meets it: executables where ros2 run looks, ament index."""
import configparser
import os
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.name for p in (ROOT / 'src').iterdir() if (p / 'package.xml').is_file())


def install_prefix():
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix and Path(prefix).parent.name == 'install':
            return Path(prefix).parent
    pytest.skip('workspace not built/sourced (run through tools/ros_env after make build)')


def console_scripts(package):
    prefix = install_prefix() / package / 'lib' / 'python3.11' / 'site-packages'
    entry_points = list(prefix.glob('%s-*.egg-info/entry_points.txt' % package))
    if not entry_points:
        return []
    parser = configparser.ConfigParser()
    parser.read(entry_points[0])
    return list(parser['console_scripts']) if parser.has_section('console_scripts') else []


def test_every_package_is_a_valid_ament_python_package():
    assert {'omni_calib', 'omni_tracker', 'omni_localizer', 'agv_base_driver',
            'omni_bringup'} <= set(PACKAGES)
    for package in PACKAGES:
        root = ET.parse(ROOT / 'src' / package / 'package.xml').getroot()
        assert root.get('format') == '3', package
        assert root.findtext('name') == package
        assert root.find('export').findtext('build_type') == 'ament_python'
        setup_cfg = configparser.ConfigParser()
        setup_cfg.read(ROOT / 'src' / package / 'setup.cfg')
        assert setup_cfg['install']['install_scripts'] == '$base/lib/%s' % package
        assert (ROOT / 'src' / package / 'resource' / package).is_file()
        assert "extras_require={'test': ['pytest'" in (ROOT / 'src' / package
                                                       / 'setup.py').read_text()


@pytest.mark.parametrize('package', PACKAGES)
def test_executables_and_ament_index_are_installed(package):
    install = install_prefix()
    index = install / package / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
    assert index.is_file(), index
    assert (install / package / 'share' / package / 'package.xml').is_file()
    for script in console_scripts(package):
        executable = install / package / 'lib' / package / script
        assert executable.is_file() and os.access(executable, os.X_OK), executable


def test_bringup_ships_the_dds_profiles_and_launch_file():
    share = install_prefix() / 'omni_bringup' / 'share' / 'omni_bringup'
    assert (share / 'config' / 'fastdds_localhost_shm.xml').is_file()
    assert (share / 'config' / 'fastdds_large_shm.xml').is_file()
    launch = share / 'launch' / 'omni_graph.launch.py'
    compile(launch.read_text(), str(launch), 'exec')  # launch itself is not installable here


def test_environment_is_not_reinstalled_when_the_lock_is_unchanged():
    # `make -q` exits 0 only when the target is up to date: a second `make test` skips the install.
    result = subprocess.run(['make', '-q', 'env'], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
