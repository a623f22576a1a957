"""
Every package declares what it imports, its dependency graph has no cycle, every key resolves.

An import in a package's own modules needs an exec_depend (or depend) in its package.xml; an
import only its tests make needs a test_depend. Module names map to rosdep keys below; a key is
a workspace package, a ROS 2 package or one of the verified keys in test/rosdep_keys.yaml.
"""
import ast
import os
import sys
import xml.etree.ElementTree as ElementTree

import pytest
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SRC = os.path.join(ROOT, 'src')
KEYS_FILE = os.path.join(ROOT, 'test', 'rosdep_keys.yaml')
RUN_TAGS = ('depend', 'exec_depend')
ALL_TAGS = ('depend', 'exec_depend', 'build_depend', 'build_export_depend', 'buildtool_depend',
            'test_depend')

# Third-party Python modules -> their rosdep keys (each key is listed in rosdep_keys.yaml).
THIRD_PARTY = {
    'numpy': 'python3-numpy',
    'cv2': 'python3-opencv',
    'sklearn': 'python3-sklearn',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'tqdm': 'python3-tqdm',
    'serial': 'python3-serial',
    'rosbags': 'python3-rosbags-pip',
    'mcap': 'python3-mcap-pip',
    'pytest': 'python3-pytest',
    'hypothesis': 'python3-hypothesis',
}


def workspace_packages():
    return sorted(name for name in os.listdir(SRC)
                  if os.path.isfile(os.path.join(SRC, name, 'package.xml')))


def declared(package, tags):
    root = ElementTree.parse(os.path.join(SRC, package, 'package.xml')).getroot()
    return {element.text.strip() for tag in tags for element in root.iter(tag)}


def known_keys():
    with open(KEYS_FILE) as stream:
        data = yaml.safe_load(stream)
    return set(data['ros_packages']), set(data['rosdep_keys'])


def imported_modules(path):
    """Top-level modules a file imports (anywhere in it), and the pytest plugins it names."""
    with open(path) as stream:
        tree = ast.parse(stream.read(), path)
    modules = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            modules.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            modules.add(node.module.split('.')[0])
        elif isinstance(node, ast.Assign) and any(
                isinstance(target, ast.Name) and target.id == 'pytest_plugins'
                for target in node.targets):
            modules.update(plugin.value.split('.')[0] for plugin in node.value.elts)
    return modules


def uses_benchmark_fixture(path):
    with open(path) as stream:
        tree = ast.parse(stream.read(), path)
    return any(isinstance(node, ast.FunctionDef) and node.name.startswith('test')
               and any(arg.arg == 'benchmark' for arg in node.args.args)
               for node in ast.walk(tree))


def python_files(folder):
    for directory, _, files in os.walk(folder):
        for name in sorted(files):
            if name.endswith('.py'):
                yield os.path.join(directory, name)


def helper_modules():
    """Map the helper modules of each test folder (imported by bare name) to their package."""
    helpers = {}
    for package in workspace_packages():
        folder = os.path.join(SRC, package, 'test')
        for name in os.listdir(folder) if os.path.isdir(folder) else ():
            if name.endswith('.py') and not name.startswith(('test_', 'conftest')):
                helpers[name[:-3]] = package
    return helpers


def module_key(module, package):
    """Return the dependency key an import of ``module`` needs, or None when it needs none."""
    ros_packages, _ = known_keys()
    if module == package or module in sys.stdlib_module_names or module == '__future__':
        return None
    if module in helper_modules():
        owner = helper_modules()[module]
        return None if owner == package else owner
    if module in workspace_packages() or module in ros_packages:
        return module
    if module in THIRD_PARTY:
        return THIRD_PARTY[module]
    raise AssertionError('%s imports %r: add its rosdep key to THIRD_PARTY (or the ROS package '
                         'to test/rosdep_keys.yaml)' % (package, module))


def required_keys(package):
    """(keys its own modules need, keys only its tests need)."""
    shipped, tested = set(), set()
    for path in python_files(os.path.join(SRC, package, package)):
        shipped |= {module_key(m, package) for m in imported_modules(path)} - {None}
    for path in python_files(os.path.join(SRC, package, 'test')):
        tested |= {module_key(m, package) for m in imported_modules(path)} - {None}
        if uses_benchmark_fixture(path):
            tested.add('python3-pytest-benchmark')
    return shipped, tested - shipped


@pytest.mark.parametrize('package', workspace_packages())
def test_every_import_is_declared_in_package_xml(package):
    shipped, tested = required_keys(package)
    run = declared(package, RUN_TAGS)
    assert not shipped - run, 'exec_depend missing in %s/package.xml: %s' % (
        package, sorted(shipped - run))
    test = declared(package, RUN_TAGS + ('test_depend',))
    assert not tested - test, 'test_depend missing in %s/package.xml: %s' % (
        package, sorted(tested - test))


@pytest.mark.parametrize('package', workspace_packages())
def test_every_dependency_key_resolves(package):
    ros_packages, rosdep_keys = known_keys()
    keys = declared(package, ALL_TAGS)
    unknown = keys - set(workspace_packages()) - ros_packages - rosdep_keys
    assert not unknown, '%s/package.xml: keys rosdep cannot resolve: %s' % (
        package, sorted(unknown))


def test_the_listed_ros_packages_are_ros_packages():
    # The Python ones are importable from the environment's ros-jazzy-* wheels; the rest are
    # ROS 2 Jazzy packages this environment does not carry (launch needs a full install).
    ros_packages, _ = known_keys()
    import importlib.util
    missing = sorted(name for name in ros_packages - {'launch', 'launch_ros'}
                     if importlib.util.find_spec(name) is None)
    assert not missing, missing


def test_the_dependency_graph_has_no_cycle():
    workspace = set(workspace_packages())
    edges = {package: declared(package, ALL_TAGS) & workspace for package in workspace}
    state = {}

    def visit(package, path):
        state[package] = 'open'
        for dependency in sorted(edges[package]):
            if state.get(dependency) == 'open':
                cycle = path[path.index(dependency):] + [dependency]
                raise AssertionError('dependency cycle: %s' % ' -> '.join(cycle))
            if dependency not in state:
                visit(dependency, path + [dependency])
        state[package] = 'done'

    for package in sorted(workspace):
        if package not in state:
            visit(package, [package])
