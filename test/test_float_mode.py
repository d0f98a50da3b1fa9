"""Flush-to-zero reaches torch's OpenMP workers, not only the calling thread."""

import subprocess
import sys

# torch.mul on two threads splits a large tensor between the main thread and a worker; with
# denormals-are-zero in force in both, 1e-39 * 1.0 is 0 everywhere. The worker pool is made
# by the first multiplication, before any flag is set, as in a process that computed
# something before the trainer started.
SCRIPT = """
import numpy as np, torch
from hrl_agent.learn.float_mode import set_flush_denormal
torch.set_num_threads(2)
x = torch.from_numpy(np.full(4_000_000, 1e-39, np.float32))
nonzero = lambda: int(torch.mul(x, 1.0).count_nonzero())
before = nonzero()
torch.set_flush_denormal(True)
main_only = nonzero()
reached = set_flush_denormal(True)
everywhere = nonzero()
set_flush_denormal(False)
print(before, main_only, reached, everywhere, nonzero())
"""


def test_flush_denormal_reaches_the_openmp_workers():
    out = subprocess.run([sys.executable, '-c', SCRIPT], capture_output=True, text=True,
                         check=True).stdout.split()
    before, main_only, reached, everywhere, after = out
    assert int(before) == 4_000_000
    # torch's own setter leaves the worker's share of the tensor unflushed
    assert 0 < int(main_only) < 4_000_000
    assert reached == 'True'
    assert int(everywhere) == 0
    assert int(after) == 4_000_000
