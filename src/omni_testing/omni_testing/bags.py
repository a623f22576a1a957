"""
The committed bags (the workspace's ``bags/``) for tests: found by path, or the test is skipped.

Searched upward from the working directory and from this file, so it works from the source tree
and from ``install/``.
"""
import os

import pytest


def find_committed_bag(name):
    """Return the path of ``bags/<name>`` (a rosbag2 folder), or None when it is not there."""
    here = os.path.dirname(os.path.realpath(__file__))
    for start in (os.getcwd(), here):
        path = start
        while True:
            candidate = os.path.join(path, 'bags', name)
            if os.path.isfile(os.path.join(candidate, 'metadata.yaml')):
                return candidate
            parent = os.path.dirname(path)
            if parent == path:
                break
            path = parent
    return None


def committed_bag(name):
    """Return the path of ``bags/<name>``; skip the calling test when it is not in the checkout."""
    path = find_committed_bag(name)
    if path is None:
        pytest.skip('bags/%s is not in this checkout (generate it with omni_sim)' % name)
    return path
