"""
How a node's process uses the machine: large buffers kept, OpenCV's work in the calling thread.

omni_common.node_main does both for every node executable (OpenCV once the nodes are built,
so their modules have imported it):

* Large buffers stay in the process's heap, so a 1.9 MB frame costs no page faults. glibc
  serves every allocation above its mmap threshold (128 KiB at first, raised on the fly only
  up to the largest block freed so far) with a fresh mapping and unmaps it on free, and it
  gives the heap's free top back to the kernel past its trim threshold. A process receiving
  800×800 frames then maps, faults in and zeroes about 2 MB several times per frame (the
  middleware's copy, the message, the image arrays): a subscriber taking 60 Hz frames spent
  5.1 ms of CPU per frame, 1.6 ms with both thresholds raised, as here. Memory freed stays
  with the process for the next frame; what it holds is bounded by its peak use.
* OpenCV's thread pool is off. The nodes work on small crops (blob labelling, dilation,
  colour conversion of a few hundred pixels), where waking the pool's threads cost more than
  the work (connectedComponents: 0.7 ms instead of 0.04), and the pool's workers spin
  (sched_yield) after every job: 16 % of a tracker process's CPU in the multi-process graph.
"""
import ctypes
import ctypes.util
import functools
import sys

# mallopt parameter numbers (glibc malloc.h)
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024      # glibc's maximum on 64-bit
TRIM_THRESHOLD_BYTES = 128 * 1024 * 1024


@functools.cache
def keep_large_buffers():
    """Raise glibc's mmap and trim thresholds, once per process; False where there is no glibc."""
    return (_mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
            and _mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))


def _mallopt(parameter, value):
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6')
        return bool(libc.mallopt(parameter, value))
    except (OSError, AttributeError):      # not glibc (musl, macOS): its allocator as it is
        return False


def opencv_in_calling_thread():
    """Turn OpenCV's thread pool off if this process uses OpenCV (imported); True if it did."""
    cv2 = sys.modules.get('cv2')
    if cv2 is None:
        return False
    cv2.setNumThreads(1)
    return True
