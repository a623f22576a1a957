"""
Read user-supplied files safely: regular files only, bounded size, YAML with bounded nesting.

A FIFO or a device named as a calibration or parameter file would block ``open()`` or feed
bytes forever; a deeply nested YAML document makes the recursive composer of PyYAML raise
RecursionError. Every reader of a YAML file (calibration, parameters, paths, scenes, truth)
goes through ``load_yaml_file`` and gets one ``SafeFileError`` whose message names the file
and says what is wrong.
"""
import fcntl
import os
import stat

import yaml

MAX_YAML_BYTES = 16 * 1024 * 1024
# far deeper than any file of this workspace (at most 5 levels), far below Python's recursion limit
MAX_YAML_DEPTH = 64

_KINDS = ((stat.S_ISDIR, 'a directory'), (stat.S_ISFIFO, 'a FIFO'), (stat.S_ISCHR, 'a device'),
          (stat.S_ISBLK, 'a device'), (stat.S_ISSOCK, 'a socket'))


class SafeFileError(ValueError):
    """A file that cannot be read safely; the message names it and says why."""


def _kind(mode):
    return next((name for test, name in _KINDS if test(mode)), 'not a regular file')


def check_regular_file(path):
    """Raise SafeFileError unless ``path`` names a readable regular file (symlinks followed)."""
    try:
        mode = os.stat(path).st_mode
    except OSError as exc:
        raise SafeFileError('%s: cannot read: %s' % (path, exc.strerror or exc)) from None
    if not stat.S_ISREG(mode):
        raise SafeFileError('%s is %s, not a regular file' % (path, _kind(mode)))


def output_problem(path, replace, option):
    """
    Say in one line why an output file cannot be written, or None when it can.

    A file already there is kept unless ``replace`` (the tool's ``option`` says so): nothing
    the user recorded is lost. A missing folder is named before any work is done.
    """
    if path is None:
        return None
    if os.path.exists(path) and not replace:
        return '%s exists; not overwriting it (pass %s)' % (path, option)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        return 'cannot write %s: folder %s does not exist' % (path, folder)
    return None


def open_regular_file(path, max_bytes=None):
    """
    Open ``path`` for binary reading, refusing anything but a regular file of at most max_bytes.

    The file is opened non-blocking and checked on the descriptor, so a FIFO swapped in after a
    check cannot block the caller either.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, 'O_CLOEXEC', 0))
    except OSError as exc:
        raise SafeFileError('%s: cannot read: %s' % (path, exc.strerror or exc)) from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise SafeFileError('%s is %s, not a regular file' % (path, _kind(info.st_mode)))
        if max_bytes is not None and info.st_size > max_bytes:
            raise SafeFileError('%s is %d bytes, more than the %d accepted'
                                % (path, info.st_size, max_bytes))
        fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) & ~os.O_NONBLOCK)
        return os.fdopen(fd, 'rb')
    except BaseException:
        os.close(fd)
        raise


def _loader():
    return getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def _check_depth(text, where, max_depth):
    # The event parser is iterative: it sees the nesting before the recursive composer does.
    depth = 0
    for event in yaml.parse(text, Loader=_loader()):
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > max_depth:
                line = event.start_mark.line + 1 if event.start_mark else '?'
                raise SafeFileError('%s: YAML nested deeper than %d levels (line %s)'
                                    % (where, max_depth, line))
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1


def parse_yaml(text, where, max_depth=MAX_YAML_DEPTH):
    """``yaml.safe_load`` of ``text`` with bounded nesting; SafeFileError names ``where``."""
    try:
        _check_depth(text, where, max_depth)
        return yaml.load(text, Loader=_loader())
    except yaml.YAMLError as exc:
        raise SafeFileError('%s is not valid YAML: %s' % (where, ' '.join(str(exc).split())))\
            from None
    except RecursionError:  # anchors/aliases can still nest past the event check
        raise SafeFileError('%s: YAML nested too deeply' % where) from None


def load_yaml_file(path, max_bytes=MAX_YAML_BYTES, max_depth=MAX_YAML_DEPTH):
    """
    Read and parse a YAML file: regular file, at most max_bytes, UTF-8, bounded nesting.

    Returns the plain data (``yaml.safe_load``); raises SafeFileError with a one-line reason.
    """
    with open_regular_file(path, max_bytes) as stream:
        try:
            raw = stream.read()
        except OSError as exc:
            raise SafeFileError('%s: cannot read: %s' % (path, exc.strerror or exc)) from None
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise SafeFileError('%s is not UTF-8 text (byte %d)' % (path, exc.start)) from None
    return parse_yaml(text, path, max_depth)
