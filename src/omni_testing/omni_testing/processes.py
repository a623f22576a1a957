"""
Start workspace executables as separate processes, the way ``ros2 run`` does.

Used by the tools that run a whole graph (bag_eval, closed_loop) and by the tests. The children
run in sessions of their own (a Ctrl-C in the terminal reaches only the tool, which stops them in
order), so whoever starts them must stop them: SIGTERM to the starting process raises
KeyboardInterrupt as SIGINT does, and its ``finally`` / fixture teardown stops them instead of
leaving them running.
"""
import os
import signal
import subprocess
import threading
import time

import yaml

ABORT_GRACE_S = 5.0   # s for a hung process to write its stacks (SIGABRT) before SIGKILL


def find_executable(package, executable):
    """Resolve ``<prefix>/lib/<package>/<executable>`` over AMENT_PREFIX_PATH, like ros2 run."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = os.path.join(prefix, 'lib', package, executable)
        if prefix and os.access(candidate, os.X_OK):
            return candidate
    raise FileNotFoundError(
        "executable '%s' of package '%s' not found on AMENT_PREFIX_PATH (is the workspace built "
        'and install/local_setup.bash sourced?)' % (executable, package))


def interrupt_on_sigterm():
    """
    Let SIGTERM raise KeyboardInterrupt, and SIGINT too where it was ignored (main thread).

    The children are stopped with SIGINT, and an ignored signal stays ignored across exec:
    started from a background job of a script (``cmd &``: the shell ignores SIGINT there), every
    node would ignore the SIGINT meant to stop it, as programs do that were started that way.
    A handler of ours is reset to the default in each child, so the children take SIGINT.
    """
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        signal.signal(signal.SIGTERM, signal.default_int_handler)
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def write_params_file(path, node_name, params):
    """Write a ``--params-file`` YAML for one node."""
    with open(path, 'w') as f:
        yaml.safe_dump({node_name: {'ros__parameters': params}}, f)
    return path


class NodeProcess:
    def __init__(self, name, popen, log_path):
        self.name = name
        self.popen = popen
        self.log_path = log_path

    @property
    def pid(self):
        return self.popen.pid

    def alive(self):
        return self.popen.poll() is None

    def log(self):
        try:
            with open(self.log_path, errors='replace') as f:
                return f.read()
        except OSError:
            return ''

    def stop(self, sig=signal.SIGINT, timeout=10.0):
        """Signal the process and wait; escalate to SIGKILL. Returns the exit code."""
        if self.alive():
            self.popen.send_signal(sig)
            self.wait_for_exit(timeout)
        return self.popen.returncode

    def wait_for_exit(self, timeout):
        """
        Wait up to ``timeout`` s for the exit and return its code; None if it had to be killed.

        A process still running then gets SIGABRT first: Python's faulthandler (on in every
        process started here, PYTHONFAULTHANDLER) writes every thread's stack to the log, so
        a hang says where it hung; then SIGKILL.
        """
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            pass
        self.popen.send_signal(signal.SIGABRT)
        try:
            self.popen.wait(ABORT_GRACE_S)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait(5)
        return None

    def kill(self):
        return self.stop(signal.SIGKILL, 5.0)


class NodeProcesses:
    """A set of started processes, each logging to its own file."""

    def __init__(self, log_dir):
        self.log_dir = str(log_dir)
        self.processes = []
        interrupt_on_sigterm()

    def start(self, package, executable, args=(), params=None, node_name=None, ros_args=(),
              name=None, env=None):
        """Run an executable; ``params`` (a dict) goes in through a generated --params-file."""
        path = find_executable(package, executable)
        name = name or node_name or executable
        cmd = [path] + [str(a) for a in args]
        extra_ros = [str(a) for a in ros_args]
        if params:
            params_path = os.path.join(self.log_dir, '%s-%d.params.yaml'
                                       % (name, len(self.processes)))
            write_params_file(params_path, '/**', params)
            extra_ros += ['--params-file', params_path]
        if node_name:
            extra_ros += ['-r', '__node:=%s' % node_name]
        if extra_ros:
            cmd += ['--ros-args'] + extra_ros
        return self.start_command(cmd, name=name, env=env)

    def start_graph_node(self, node, parameters, args=(), env=None, namespace=None):
        """
        Run one node of omni_bringup.graph with its parameter list (files and dicts).

        Dicts go in through generated parameter files, in order, so later entries win as they do
        in launch_ros; remappings, the node name and ``namespace`` (``__ns``: the robot the node
        belongs to) are passed as --ros-args.
        """
        ros_args = ['-r', '__ns:=%s' % namespace] if namespace else []
        for index, entry in enumerate(parameters):
            if isinstance(entry, dict):
                entry = write_params_file(
                    os.path.join(self.log_dir, '%s-%d-%d.params.yaml'
                                 % (node.name, len(self.processes), index)),
                    '/**/' + node.name, entry)
            ros_args += ['--params-file', str(entry)]
        for source, target in node.remappings:
            ros_args += ['-r', '%s:=%s' % (source, target)]
        return self.start(node.package, node.executable, args=args, node_name=node.name,
                          ros_args=ros_args, env=env)

    def start_command(self, cmd, name, env=None):
        log_path = os.path.join(self.log_dir, '%s-%d.log' % (name, len(self.processes)))
        child_env = dict(os.environ if env is None else env)
        child_env.setdefault('PYTHONUNBUFFERED', '1')
        child_env.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '0')
        child_env.setdefault('PYTHONFAULTHANDLER', '1')   # stacks in the log if it hangs
        log_file = open(log_path, 'w')
        popen = subprocess.Popen(cmd, stdout=log_file, stderr=subprocess.STDOUT, env=child_env,
                                 stdin=subprocess.DEVNULL, start_new_session=True)
        log_file.close()
        proc = NodeProcess(name, popen, log_path)
        self.processes.append(proc)
        return proc

    def stop_all(self):
        for proc in reversed(self.processes):
            proc.stop()

    def dump_logs(self):
        return '\n'.join('===== %s (pid %d, rc %s)\n%s'
                         % (p.name, p.pid, p.popen.returncode, p.log())
                         for p in self.processes)


def wait_until(predicate, timeout, period=0.05):
    """Poll ``predicate`` until it is truthy or ``timeout`` seconds pass; return its last value."""
    deadline = time.monotonic() + timeout
    value = predicate()
    while not value and time.monotonic() < deadline:
        time.sleep(period)
        value = predicate()
    return value
