"""``dualarm.core.jit.is_cached``: whether a kernel's next call compiles or loads it.

The CLI's progress bars say "compiling the kernels, once" when the command's main kernel is
not in numba's cache yet (the first run after installing takes tens of seconds there).
"""

import os
import subprocess
import sys

_PROBE = """
from dualarm.core import laws
from dualarm.core.jit import is_cached

print(is_cached(laws.logit))
laws.logit(0.25)
print(is_cached(laws.logit))
"""


def _probe(cache: str) -> list[str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    done = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                          text=True, check=True)
    return done.stdout.split()


def test_a_kernel_is_not_cached_until_compiled_once_then_cached_in_later_processes(tmp_path):
    cache = str(tmp_path / "numba")
    assert _probe(cache) == ["False", "True"]  # empty cache: compiled by the call, then saved
    assert _probe(cache) == ["True", "True"]  # a new process finds it


def test_an_object_numba_does_not_cache_gives_no_answer():
    from dualarm.core.jit import is_cached

    assert is_cached(len) is None
