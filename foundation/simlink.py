"""A tiny request/response link over loopback TCP for simulated devices that have no wire of their own.

Devices with a real wire (Alicat serial, TGA1244 VISA, Modbus) are emulated on that wire. Devices whose
real interface is a vendor SDK (the NI DAQ through nidaqmx, the Photron camera through PDC, the
solenoid's digital line) are reached in the simulator through this link, so that a simulated rig served
by ``ctc sim serve`` in one process can be driven from another.

Framing: each message is one JSON line (UTF-8, ending in ``\\n``) optionally followed by a binary
payload whose length is given by the ``"payload"`` key (bytes). A request is
``{"method": "daq.read", "params": {...}, "payload": N}``; a reply is ``{"result": ...}`` or
``{"error": "message"}``, with an optional payload (e.g. samples as little-endian float64).

The server binds to 127.0.0.1 only unless given another host explicitly.
"""

from __future__ import annotations

import json
import logging
import socket
import socketserver
import threading
from collections.abc import Callable
from typing import Any

log = logging.getLogger(__name__)

Handler = Callable[[dict[str, Any], bytes], tuple[Any, bytes]]
"""A method: (params, payload) -> (result, payload)."""


class SimLinkError(RuntimeError):
    """The far side reported an error, or the link failed."""


def _send(sock_file: Any, header: dict[str, Any], payload: bytes) -> None:
    header = dict(header, payload=len(payload))
    sock_file.write(json.dumps(header).encode() + b"\n" + payload)
    sock_file.flush()


def _receive(sock_file: Any) -> tuple[dict[str, Any], bytes]:
    line = sock_file.readline()
    if not line:
        raise SimLinkError("link closed by the other side")
    header = json.loads(line)
    size = int(header.get("payload", 0))
    payload = sock_file.read(size) if size else b""
    if len(payload) != size:
        raise SimLinkError("link closed in the middle of a payload")
    return header, payload


class SimLinkServer:
    """Serve registered methods on a loopback TCP port in a background thread."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        self._methods: dict[str, Handler] = {}
        methods = self._methods

        class _RequestHandler(socketserver.StreamRequestHandler):
            def handle(self) -> None:
                try:
                    self._serve()
                except OSError as exc:  # the client went away mid-reply (killed, Ctrl-C): not our error
                    log.debug("simlink client %s gone: %s", self.client_address, exc)

            def _serve(self) -> None:
                while True:
                    try:
                        header, payload = _receive(self.rfile)
                    except (SimLinkError, ConnectionError, ValueError):
                        return
                    method = header.get("method", "")
                    try:
                        handler = methods[method]
                    except KeyError:
                        _send(self.wfile, {"error": f"unknown method {method!r}"}, b"")
                        continue
                    try:
                        result, out = handler(header.get("params", {}), payload)
                    except Exception as exc:  # report to the client, keep serving
                        log.debug("simlink method %s failed: %s", method, exc)
                        _send(self.wfile, {"error": f"{type(exc).__name__}: {exc}"}, b"")
                        continue
                    _send(self.wfile, {"result": result}, out)

        class _Server(socketserver.ThreadingTCPServer):
            daemon_threads = True
            allow_reuse_address = True

        self._server = _Server((host, port), _RequestHandler)
        self._thread: threading.Thread | None = None

    @property
    def address(self) -> tuple[str, int]:
        """(host, port) the server listens on."""
        host, port = self._server.server_address[:2]
        return str(host), int(port)

    def register(self, method: str, handler: Handler) -> None:
        """Serve ``method`` (e.g. ``"daq.read"``) with ``handler``."""
        self._methods[method] = handler

    def start(self) -> SimLinkServer:
        self._thread = threading.Thread(target=self._server.serve_forever, name="simlink", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._server.shutdown()
        self._server.server_close()


class SimLinkClient:
    """Call methods on a :class:`SimLinkServer`. Thread-safe (one request at a time)."""

    def __init__(self, host: str, port: int, timeout_s: float = 5.0) -> None:
        self._sock = socket.create_connection((host, port), timeout=timeout_s)
        self._file = self._sock.makefile("rwb")
        self._lock = threading.Lock()

    def call(
        self,
        method: str,
        params: dict[str, Any] | None = None,
        payload: bytes = b"",
        timeout_s: float | None = None,
    ) -> tuple[Any, bytes]:
        """Send a request and wait for its reply; raises :class:`SimLinkError` on an error reply.

        ``timeout_s`` replaces the link's timeout for this call (a method that computes for long).
        """
        with self._lock:
            default = self._sock.gettimeout()
            try:
                if timeout_s is not None:
                    self._sock.settimeout(timeout_s)
                _send(self._file, {"method": method, "params": params or {}}, payload)
                header, out = _receive(self._file)
            except OSError as exc:
                waited = timeout_s if timeout_s is not None else default
                raise SimLinkError(f"simulator link to {method}: {exc} (waited {waited} s)") from exc
            finally:
                self._sock.settimeout(default)
        if "error" in header:
            raise SimLinkError(header["error"])
        return header.get("result"), out

    def close(self) -> None:
        self._file.close()
        self._sock.close()
