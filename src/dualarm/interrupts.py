"""Signals in the ``dualarm`` command: Ctrl-C and SIGTERM become one line and exit 130 / 143.

:func:`dualarm.cli.main` installs these handlers for the duration of a command. SIGINT
raises ``KeyboardInterrupt`` and SIGTERM :class:`Terminated` in the main thread, so that
``finally`` blocks run (pools and Dask clusters close, temporaries are removed). Three
refinements make that hold *anywhere* in a command:

* **Deferral.** Inside code where an exception raised by a handler is lost or garbled
  (numba's dispatcher, the import system, finalisers, fork hooks, and the
  :func:`critical` sections of this package) the signal is kept and re-examined every
  ``_RETRY_S`` s through SIGALRM.
* **Swallowed exceptions.** A raised interrupt is watched every ``_WATCH_S`` s; if nothing
  handles it any more and ``main`` has not reported it, C code swallowed it and it is
  raised again.
* **Watchdog.** Compiled kernels (numba ``nogil``) run no handler until they return; a
  thread reading ``signal.set_wakeup_fd`` ends the process after ``_GRACE_S`` s if the main
  thread has not acted (:func:`_abandon`: outputs' temporaries and empty folders removed,
  ``multiprocessing`` children ended).
"""

from __future__ import annotations

import re
import signal
import sys
import threading
import time
from collections.abc import Callable


class Terminated(BaseException):
    """Raised in the main thread by SIGTERM, so that ``finally`` blocks run (pools close)."""


_UNSAFE_MODULES = ("numba", "llvmlite", "weakref", "importlib", "logging",
                   "multiprocessing.popen_fork", "OpenGL", "matplotlib", "PIL", "zipfile")
"""Code in which a signal handler must not raise: numba's Python code called from its C
dispatcher (the exception comes out as ``SystemError: CPUDispatcher(...) returned a result
with an exception set``), the import machinery (a C extension being initialised, e.g.
MuJoCo's, turns it into ``ImportError: initialization failed``), finalisers (``__del__``,
``weakref``) and at-fork hooks (``logging``'s, run while ``multiprocessing`` forks), where the
exception is printed and swallowed, and PyOpenGL's argument converters, called by ``ctypes``,
which turns the exception into ``ArgumentError: argument 1: KeyboardInterrupt``. Also
matplotlib and Pillow (their C code turns it into e.g. ``ValueError: Invalid affine
transformation matrix``) and ``zipfile`` (``np.savez``: a ZipFile cut while closing a member
complains in ``__del__``)."""
_RETRY_S = 0.02  # how often a deferred signal is looked at again (s)
_WATCH_S = 0.2  # how often a raised one is checked for having been swallowed (s)
_pending: list[int] = []  # a signal deferred out of unsafe code
_raised: list[int] = []  # a signal raised as an exception that main() has not reported yet


def raise_pending() -> None:
    """Act now on a signal still deferred (it came during unsafe code the command ended in)."""
    if _pending:
        _on_signal(_pending[0], None)


def exit_at_once(signum: int, frame: object) -> None:
    """A handler for the start of the command, before :func:`install_handlers`.

    Nothing has been written yet (modules are being imported): print the one line and end
    the process without unwinding (an exception raised inside an import could be garbled).
    """
    import os

    word, code = ("terminated", 143) if signum == signal.SIGTERM else ("interrupted", 130)
    os.write(2, f"dualarm: {word}\n".encode())
    os._exit(code)


_critical: list[bool] = []  # the critical() blocks being run


class _Critical:
    """The context manager of :func:`critical`.

    A class, not a generator: cheap enough (about 0.2 us) to wrap every QP solve of the tick.
    """

    __slots__ = ()

    def __enter__(self) -> None:
        _critical.append(True)

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        _critical.pop()
        if (exc_type is None and not _critical and _pending
                and threading.current_thread() is threading.main_thread()):
            _on_signal(_pending[0], None)


_CRITICAL = _Critical()


def critical() -> _Critical:
    """Defer SIGINT / SIGTERM while the block runs; act on one that came, after it.

    For work that cannot be undone if cut in the middle, such as starting a Dask
    ``LocalCluster`` (an interrupted constructor leaves worker processes and semaphores
    nobody can close), or a call into a compiled solver that turns an exception raised
    inside it into a different error (DAQP reports a ``KeyboardInterrupt`` raised while it
    reads its arrays as a ``ValueError``). Only has an effect under :func:`install_handlers`.
    """
    return _CRITICAL


def _unsafe(frame: object) -> bool:
    """Whether raising in ``frame`` (a signal handler's frame) could be lost or garbled."""
    return bool(_critical) or unsafe_code(frame)


def unsafe_code(frame: object, stop: object = None) -> bool:
    """Whether ``frame`` or a caller of it is code where a raised exception is lost or garbled.

    A ``__del__`` or a module of :data:`_UNSAFE_MODULES` (a weakref callback, matplotlib,
    numba, ...). For signal handlers (also those of worker processes). ``stop``: a code
    object where the walk ends (that frame and its callers are not looked at): a forked
    worker's entry point, below which ``multiprocessing``'s fork frames stay for the
    worker's whole life.
    """
    f = frame
    while f is not None and f.f_code is not stop:  # type: ignore[attr-defined]
        code = f.f_code  # type: ignore[attr-defined]
        if code.co_name == "__del__" or f.f_globals.get(  # type: ignore[attr-defined]
                "__name__", "").startswith(_UNSAFE_MODULES):
            return True
        f = f.f_back  # type: ignore[attr-defined]
    return False


def _on_signal(signum: int, frame: object) -> None:
    """SIGINT / SIGTERM: raise ``KeyboardInterrupt`` / ``Terminated`` in the main thread.

    Inside numba's, the import system's or a finaliser's code the signal is deferred and
    re-examined every ``_RETRY_S`` s (through SIGALRM) until the main thread is in ordinary
    code; compiled nopython loops run no handler at all, so it is acted on when they return.
    Once raised, the exception is watched every ``_WATCH_S`` s: if nothing is handling it
    any more and :func:`main` has not reported it, C code swallowed it (an at-fork hook, a
    callback that prints "Exception ignored") and it is raised again.
    """
    if _unsafe(frame):
        if not _pending:
            _pending.append(signum)
        signal.setitimer(signal.ITIMER_REAL, _RETRY_S)
        return
    _pending.clear()
    _raised[:] = [signum]
    signal.setitimer(signal.ITIMER_REAL, _WATCH_S)
    if signum == signal.SIGTERM:
        raise Terminated()
    raise KeyboardInterrupt()


def _on_alarm(signum: int, frame: object) -> None:
    if _pending:
        _on_signal(_pending[0], frame)
    elif _raised:
        current = sys.exc_info()[1]
        if current is not None and from_signal(current) is not None:
            signal.setitimer(signal.ITIMER_REAL, _WATCH_S)  # still unwinding (cleanup)
        else:
            _on_signal(_raised[0], frame)  # it was swallowed


_GRACE_S = 1.0  # a signal not acted on within this time finds the main thread in a kernel
_reported: list[bool] = []  # main() has reported the signal


_ON_ABANDON: list[Callable[[], None]] = []
"""Cleanups run before an immediate exit (:func:`_abandon`), registered by the modules that own
what must be cleaned (:mod:`dualarm.io` registers its output folders), so that this module
imports none of them."""


def on_abandon(cleanup: Callable[[], None]) -> None:
    """Run ``cleanup()`` if the process must exit at once on a signal (registered once)."""
    if cleanup not in _ON_ABANDON:
        _ON_ABANDON.append(cleanup)


def _abandon(signum: int) -> None:
    """Exit now: the main thread is inside a compiled kernel that runs no signal handler.

    Nothing is being written then (files are written from Python code, which would have run
    the handler), so: remove the temporaries and empty folders of the outputs in use, end
    the ``multiprocessing`` children (the figure pool), print the one line, ``os._exit``.
    """
    import os

    for cleanup in _ON_ABANDON:
        cleanup()
    mp = sys.modules.get("multiprocessing")
    for child in mp.active_children() if mp is not None else ():
        child.terminate()
    word, code = ("terminated", 143) if signum == signal.SIGTERM else ("interrupted", 130)
    print(f"dualarm: {word}", file=sys.stderr, flush=True)
    os._exit(code)


def _watchdog(fd: int) -> None:
    """Read the signals the C handler records; act on one the main thread cannot run."""
    import os

    while True:
        try:
            data = os.read(fd, 64)
        except OSError:
            return
        if not data:
            return
        sigs = [b for b in data if b in (signal.SIGINT, signal.SIGTERM)]
        if not sigs:
            continue
        deadline = time.monotonic() + _GRACE_S
        while (time.monotonic() < deadline or _critical) and not (_raised or _reported):
            time.sleep(0.01)
        if not (_raised or _reported):
            _abandon(sigs[0])


def start_watchdog() -> tuple[int, int, int] | None:
    """Route signal numbers to a pipe (``signal.set_wakeup_fd``) read by :func:`_watchdog`.

    The compiled kernels release the GIL (``nogil``), so the watchdog thread runs while the
    main thread is inside one and, after ``_GRACE_S`` s, ends the process (:func:`_abandon`).
    """
    import os

    r, w = os.pipe()
    os.set_blocking(w, False)
    try:
        old = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    except ValueError:  # pragma: no cover - not the main thread
        os.close(r)
        os.close(w)
        return None
    threading.Thread(target=_watchdog, args=(r,), daemon=True,
                     name="dualarm-signal-watchdog").start()
    return r, w, old


def stop_watchdog(state: tuple[int, int, int] | None) -> None:
    """Undo :func:`start_watchdog` (restore the previous wakeup fd; the thread ends)."""
    import os

    if state is None:
        return
    r, w, old = state
    signal.set_wakeup_fd(old)
    os.close(w)  # the watchdog reads EOF and ends


def install_handlers() -> dict[int, object]:
    """Install the SIGINT / SIGTERM / SIGALRM handlers; return the previous ones."""
    previous: dict[int, object] = {
        s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGALRM)}
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGALRM, _on_alarm)
    return previous


def restore_handlers(previous: dict[int, object]) -> None:
    """Undo :func:`install_handlers`: timer off, state cleared, previous handlers back."""
    signal.setitimer(signal.ITIMER_REAL, 0)
    _pending.clear()
    _raised.clear()
    _reported.clear()
    for s, h in previous.items():
        signal.signal(s, h)  # type: ignore[arg-type]


def stop_watch(main_thread: bool) -> None:
    """The signal reached :func:`main`: stop watching it (and ignore repeats while exiting)."""
    if main_thread:
        _reported.append(True)
        signal.setitimer(signal.ITIMER_REAL, 0)
        _pending.clear()
        _raised.clear()


def from_signal(exc: BaseException) -> BaseException | None:
    """The KeyboardInterrupt / Terminated behind ``exc``, if any.

    Follows ``__cause__`` / ``__context__`` (a ``SystemError`` from numba, an error a
    library raised ``from`` the interrupt), and reads ``ctypes.ArgumentError`` messages.
    """
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, (KeyboardInterrupt, Terminated)):
            return e
        found = re.match(r"argument \d+: (KeyboardInterrupt|Terminated)\b", str(e))
        if type(e).__name__ == "ArgumentError" and found:  # ctypes keeps only the name
            return Terminated() if found[1] == "Terminated" else KeyboardInterrupt()
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return None


