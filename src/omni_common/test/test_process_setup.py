"""A node process's setup: large buffers stay in the heap, OpenCV works in the calling thread."""
import subprocess
import sys

import pytest

FAULTS_PER_FRAME = """
import resource, sys
import numpy as np
if sys.argv[1] == 'kept':
    from omni_common.process_setup import keep_large_buffers
    assert keep_large_buffers()
def frame():                             # two 1.9 MB buffers, as a received frame
    return np.frombuffer(bytes(800 * 800 * 3), np.uint8).copy()
for _ in range(5):                       # the first ones fault in; glibc's threshold adapts
    frame()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(50):
    frame()
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 50)
"""


def faults_per_frame(mode):
    output = subprocess.run([sys.executable, '-c', FAULTS_PER_FRAME, mode], check=True,
                            capture_output=True, text=True).stdout
    return float(output)


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='glibc only')
def test_a_frame_sized_buffer_is_reused_not_mapped_again():
    default, kept = faults_per_frame('default'), faults_per_frame('kept')
    # 1.9 MB is about 470 pages: mapped afresh, most of them fault in every time
    assert default > 100 and kept < 5, (default, kept)


def test_opencv_works_in_the_calling_thread_once_the_process_uses_it():
    script = ('import sys; from omni_common.process_setup import opencv_in_calling_thread\n'
              'assert not opencv_in_calling_thread() and "cv2" not in sys.modules\n'
              'import cv2\n'
              'assert opencv_in_calling_thread() and cv2.getNumThreads() == 1\n')
    subprocess.run([sys.executable, '-c', script], check=True)
