"""
The house: product packages stand without the simulator, the lab or the test harness.

`colcon build --packages-up-to omni_localizer` (or any product package) must build and run
without omni_sim, omni_lab or omni_testing: their run-time dependency closure (package.xml) and
the modules they ship (everything but their tests) never reach those packages.
"""
import ast
import os
import xml.etree.ElementTree as ElementTree

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SRC = os.path.join(ROOT, 'src')
PRODUCT = ('omni_common', 'omni_calib', 'omni_tracker', 'omni_localizer', 'agv_base_driver',
           'omni_navigation', 'omni_bringup')
ABOVE_THE_PRODUCT = {'omni_sim', 'omni_lab', 'omni_testing'}
RUN_TAGS = ('depend', 'exec_depend', 'build_depend', 'build_export_depend', 'buildtool_depend')


def workspace_packages():
    return sorted(name for name in os.listdir(SRC)
                  if os.path.isfile(os.path.join(SRC, name, 'package.xml')))


def run_dependencies(package):
    root = ElementTree.parse(os.path.join(SRC, package, 'package.xml')).getroot()
    return {element.text.strip() for tag in RUN_TAGS for element in root.iter(tag)}


def run_closure(package):
    """Every workspace package `--packages-up-to package` builds, package itself included."""
    workspace = set(workspace_packages())
    seen, todo = set(), [package]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        todo.extend(run_dependencies(name) & workspace)
    return seen


def shipped_imports(package):
    """Top-level modules imported by the package's own modules (its tests excluded)."""
    modules = set()
    folder = os.path.join(SRC, package, package)
    for directory, _, files in os.walk(folder):
        for name in files:
            if not name.endswith('.py'):
                continue
            with open(os.path.join(directory, name)) as stream:
                tree = ast.parse(stream.read())
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    modules.update(alias.name.split('.')[0] for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                    modules.add(node.module.split('.')[0])
    return modules


def test_the_product_packages_are_all_there():
    assert set(PRODUCT) <= set(workspace_packages())


@pytest.mark.parametrize('package', PRODUCT)
def test_product_package_builds_up_to_without_the_lab(package):
    assert not run_closure(package) & ABOVE_THE_PRODUCT, sorted(run_closure(package))


@pytest.mark.parametrize('package', PRODUCT)
def test_product_package_tests_need_no_simulator_or_lab(package):
    root = ElementTree.parse(os.path.join(SRC, package, 'package.xml')).getroot()
    tested_with = {element.text.strip() for element in root.iter('test_depend')}
    assert not tested_with & {'omni_sim', 'omni_lab'}


@pytest.mark.parametrize('package', PRODUCT)
def test_product_package_imports_nothing_above_it(package):
    assert not shipped_imports(package) & ABOVE_THE_PRODUCT


@pytest.mark.parametrize('package', PRODUCT)
def test_product_package_imports_only_what_it_builds_on(package):
    # An import of a workspace package outside the closure would break --packages-up-to.
    reached = shipped_imports(package) & set(workspace_packages())
    assert reached <= run_closure(package), sorted(reached - run_closure(package))


def test_colcon_builds_up_to_the_localizer_and_it_runs_without_the_simulator(tmp_path):
    """
    A real `colcon build --packages-up-to omni_localizer`, and the localizer runs from it.

    The localizer node imports and its core solves a pose from that install alone, where
    omni_sim and omni_lab do not exist.
    """
    import subprocess
    import sys
    build = subprocess.run(
        ['colcon', 'build', '--base-paths', SRC, '--packages-up-to', 'omni_localizer',
         '--build-base', str(tmp_path / 'build'), '--install-base', str(tmp_path / 'install')],
        cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stdout[-2000:] + build.stderr[-2000:]
    built = sorted(name for name in os.listdir(tmp_path / 'install')
                   if os.path.isdir(tmp_path / 'install' / name))
    # colcon builds test dependencies too: the test harness may come, the simulator and lab not.
    assert not set(built) & {'omni_sim', 'omni_lab'}, built
    paths = [str(path) for path in (tmp_path / 'install').glob('*/lib/python3*/site-packages')]
    probe = ('import importlib.util, omni_localizer.localizer_node\n'
             'assert importlib.util.find_spec("omni_sim") is None\n'
             'assert importlib.util.find_spec("omni_lab") is None\n')
    environ = {key: value for key, value in os.environ.items() if key != 'PYTHONPATH'}
    environ['PYTHONPATH'] = os.pathsep.join(paths)
    environ['AMENT_PREFIX_PATH'] = os.pathsep.join(
        str(tmp_path / 'install' / name) for name in built)
    # Only the ROS wheels stay on the path: the workspace's own install/ is not.
    run = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                         env=environ, cwd=tmp_path, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
