"""The viewer answers its own page only: requests from another web origin are refused.

The rule (:func:`origin_allowed`): a request (the WebSocket handshake, or a plain HTTP
request for a file of the page) that carries an ``Origin`` header is answered only if that
origin is one of the viewer's own addresses (:func:`own_origins`):

* ``http://127.0.0.1:PORT`` and ``http://localhost:PORT``;
* ``http://HOST:PORT`` for the host the viewer was asked to listen on (``--host``);
* ``http://ADDR:PORT`` for the local address the request arrived on (so that a viewer
  listening on every interface, ``--host 0.0.0.0``, still answers its page opened by this
  machine's IP address);

where ``PORT`` is the port the request arrived on (the port actually bound). Any other
origin (another local port, another host name, ``null``, ``https://...``) and a request
with more than one ``Origin`` header get ``HTTP 403`` and one line on stderr
(:func:`refusal_line`). A request without an ``Origin`` header (``curl``, a browser's own
same-origin ``GET``) is answered as before: a browser always sends ``Origin`` when a page
opens a WebSocket or reads another origin, so this is what keeps any other page open in the
same browser (or a DNS-rebinding host name) from connecting to the viewer and reading the
run.

viser (1.1.1, the version this was written against) offers no hook for this: its
``viser.infra._infra.WebsockServer`` calls ``websockets.asyncio.server.serve(...,
process_request=...)`` in its own thread while ``viser.ViserServer`` is built. So
:func:`guard_viser` replaces ``websockets.asyncio.server.serve`` for the time the server
is built only, and changes only the call made from that viser module (any other caller
gets the original, untouched): it wraps viser's ``process_request`` (which serves the page's
files) in :class:`OriginGuard`. If viser's internals change so that the wrapper was never
called, :meth:`OriginGuard.check` raises :class:`ViserHookError` and the viewer does not
start (it never serves unguarded).
"""

from __future__ import annotations

import contextlib
import http
import sys
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from dualarm.viewer.data import ViewerDependencyError

VISER_WRITTEN_AGAINST = "1.1.1"
"""The viser version whose internals :func:`guard_viser` was written against."""
VISER_SERVE_CALLER = "viser.infra._infra"
"""The module of viser that calls ``websockets.asyncio.server.serve`` (viser 1.1.1)."""
LOCAL_NAMES = ("127.0.0.1", "localhost")
"""Hosts whose origin (at the viewer's port) is always the viewer's own."""
_MAX_SHOWN = 200
"""Longest origin quoted in a refusal line (characters)."""
_PATCH_LOCK = threading.Lock()


class ViserHookError(ViewerDependencyError):
    """viser's internals are not those :func:`guard_viser` knows: the viewer cannot start."""


def _authority(host: str, port: int) -> str:
    host = host.lower().strip("[]")
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


def own_origins(port: int, hosts: Iterable[str] = ()) -> frozenset[str]:
    """The origins (lower case) of the viewer at ``port``: its local names and ``hosts``.

    Args:
        port: the TCP port the viewer listens on.
        hosts: further host names or addresses of the viewer (the ``--host`` given, the
            local address a request arrived on); empty strings are ignored.

    """
    names = [*LOCAL_NAMES, *(h for h in hosts if h)]
    out = {f"http://{_authority(h, port)}" for h in names}
    if port == 80:  # a browser leaves the default port out of the origin
        out |= {o.removesuffix(":80") for o in out}
    return frozenset(out)


def origin_allowed(origin: str | None, port: int, hosts: Iterable[str] = ()) -> bool:
    """Whether a request with this ``Origin`` header (``None``: none) may be answered.

    ``True`` for no header or one of :func:`own_origins` (compared without case),
    ``False`` for any other origin, ``null`` included.
    """
    if origin is None:
        return True
    return origin.lower() in own_origins(port, hosts)


def refusal_line(origin: str, what: str = "a connection") -> str:
    """The one line (no newline) that reports a refused request from ``origin``."""
    shown = origin if len(origin) <= _MAX_SHOWN else origin[:_MAX_SHOWN] + "..."
    return f"dualarm view: refused {what} from origin {shown!r} (HTTP 403)"


def _to_stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


ProcessRequest = Callable[[Any, Any], Any]
"""websockets' ``process_request(connection, request)`` hook."""


class OriginGuard:
    """Wraps the server's ``process_request`` with the origin rule (see the module).

    Args:
        host: the host the viewer listens on (``--host``).
        report: where each refusal's line goes (default: stderr).

    """

    def __init__(self, host: str, report: Callable[[str], None] = _to_stderr) -> None:
        self.host = host
        self.report = report
        #: how many times viser's call to ``serve`` was wrapped (one per port tried).
        self.installed = 0
        #: how many requests were refused.
        self.refused = 0

    def wrap(self, inner: ProcessRequest | None) -> ProcessRequest:
        """``process_request`` that applies the rule, then hands on to ``inner``."""

        def process_request(connection: Any, request: Any) -> Any:
            values = request.headers.get_all("Origin")
            if values:
                local = connection.local_address  # (addr, port, ...): what was bound
                ok = len(values) == 1 and origin_allowed(
                    values[0], int(local[1]), (self.host, str(local[0])))
                if not ok:
                    self.refused += 1
                    ws = request.headers.get("Upgrade", "").lower() == "websocket"
                    path = request.path.partition("?")[0][:_MAX_SHOWN]
                    what = "a WebSocket connection" if ws else f"an HTTP request for {path!r}"
                    self.report(refusal_line(", ".join(values), what))
                    return connection.respond(
                        http.HTTPStatus.FORBIDDEN,
                        "Forbidden: this viewer answers its own page only.\n")
            return None if inner is None else inner(connection, request)

        return process_request

    def check(self) -> None:
        """Raise :class:`ViserHookError` unless the server was built through the guard."""
        if self.installed == 0:
            import viser

            raise ViserHookError(
                f"dualarm view cannot guard viser {getattr(viser, '__version__', '?')}'s "
                f"server against other web pages (written against viser "
                f"{VISER_WRITTEN_AGAINST}: {VISER_SERVE_CALLER} no longer calls "
                "websockets.asyncio.server.serve); refusing to serve. Install "
                f"viser=={VISER_WRITTEN_AGAINST} or update dualarm.viewer.origin")


@contextlib.contextmanager
def guard_viser(host: str, report: Callable[[str], None] = _to_stderr) -> Iterator[OriginGuard]:
    """Build a ``viser.ViserServer`` inside this block: its requests go through the guard.

    Yields the :class:`OriginGuard`; call its :meth:`~OriginGuard.check` after the block
    (the server has started by then: ``ViserServer`` returns once it listens).
    """
    import websockets.asyncio.server as ws_server

    guard = OriginGuard(host, report)
    with _PATCH_LOCK:
        original = ws_server.serve

        def serve(*args: Any, **kwargs: Any) -> Any:
            # Never raise here: an exception in viser's server thread would leave
            # ViserServer() waiting forever. A call we do not recognise is left alone, and
            # guard.check() then fails loudly.
            if sys._getframe(1).f_globals.get("__name__") == VISER_SERVE_CALLER:
                kwargs["process_request"] = guard.wrap(kwargs.get("process_request"))
                guard.installed += 1
            return original(*args, **kwargs)

        ws_server.serve = serve  # type: ignore[assignment,misc]
        try:
            yield guard
        finally:
            ws_server.serve = original  # type: ignore[misc]


__all__ = ["LOCAL_NAMES", "VISER_WRITTEN_AGAINST", "OriginGuard", "ViserHookError",
           "guard_viser", "origin_allowed", "own_origins", "refusal_line"]
