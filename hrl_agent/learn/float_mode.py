"""Flush-to-zero for every thread torch computes on, OpenMP workers included.

``torch.set_flush_denormal`` sets the FTZ/DAZ bits of the calling thread's MXCSR only. Torch's
OpenMP workers are created at the first parallel operation and take the bits of the thread
that created them; a flag set after that never reaches them. With two torch threads the
worker then computes its half of an Adam step on denormal moments (values below 1.2e-38,
common in the second moments of dead units) at a fraction of the speed, and the whole step
waits for it: measured 3.5 ms against 0.7 ms.

``set_flush_denormal`` sets the flag in the calling thread and then once in every thread of
an OpenMP team of torch's current size, through ``GOMP_parallel`` of the libgomp torch
loads. Threads created later inherit it from the thread that creates them.
"""

import ctypes
import glob
import os

import torch

_REGION = ctypes.CFUNCTYPE(None, ctypes.c_void_p)
_gomp_parallel = None


def _find_gomp_parallel():
    """``GOMP_parallel`` of the libgomp torch uses, or None (another OpenMP, or none)."""
    lib_dir = os.path.join(os.path.dirname(torch.__file__), 'lib')
    for path in sorted(glob.glob(os.path.join(lib_dir, 'libgomp*.so*'))) + ['libgomp.so.1']:
        try:
            function = ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL).GOMP_parallel
        except (OSError, AttributeError):
            continue
        function.argtypes = [_REGION, ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint]
        function.restype = None
        return function
    return None


def set_flush_denormal(enabled: bool) -> bool:
    """Flush denormals to zero (or stop) in this thread and in torch's OpenMP workers.

    Returns False when only this thread could be set (torch runs several threads but not on
    GNU OpenMP); True otherwise, also when torch runs one thread and has no workers.
    """
    global _gomp_parallel
    torch.set_flush_denormal(enabled)
    threads = torch.get_num_threads()
    if threads <= 1:
        return True
    if _gomp_parallel is None:
        _gomp_parallel = _find_gomp_parallel() or False
    if not _gomp_parallel:
        return False

    @_REGION
    def region(_):
        torch.set_flush_denormal(enabled)

    _gomp_parallel(region, None, threads, 0)
    return True
