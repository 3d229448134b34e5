"""Dask worker preload: leave Ctrl-C to the process that drives the sweep.

Ctrl-C in a terminal reaches the whole process group, Dask's worker processes included; a
worker that received it would stop with a traceback on the shared stderr while the driver
is still closing the cluster. With SIGINT ignored in the workers, the driver alone acts on
it (one line, exit 130) and closes the cluster, which ends the workers. Passed to
``LocalCluster(preload=[__name__])`` by :mod:`dualarm.sweep.engine`.
"""

from __future__ import annotations

import signal
import threading
from typing import Any


def dask_setup(worker: Any) -> None:
    """Ignore SIGINT in this worker process (Dask calls this when the worker starts)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
