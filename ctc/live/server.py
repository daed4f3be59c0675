"""The live view's web server: a tornado application in its own thread, with its own event loop.

Three routes, each refusing a request without the session's token (``?token=`` or the
``X-Live-Token`` header; compared in constant time): ``GET /`` the page (its scripts inline, uPlot
vendored: nothing is fetched from elsewhere), ``GET /ws`` the websocket that pushes the feed, and
``POST /stop`` the safe stop (:meth:`foundation.live_feed.LiveFeed.request_stop`).

Every :data:`PUSH_PERIOD_S` the server takes one snapshot of the feed, turns each changed topic into JSON
once (:class:`ctc.live.message.MessageCache`) and sends each page the topics it has not seen yet. A
page whose previous message is still being written is skipped for that round (at most one message in
flight per page): a slow or closed browser costs the rig's control loop nothing, and the server
nothing but a skipped round.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import logging
import secrets
import socket
import ssl
import threading
import time
from importlib import resources
from typing import Any

import tornado.escape
import tornado.httpserver
import tornado.ioloop
import tornado.netutil
import tornado.web
import tornado.websocket

from ctc.live.message import MessageCache
from foundation.live_feed import LiveFeed

log = logging.getLogger(__name__)

PUSH_PERIOD_S = 0.25
"""Real seconds between two pushes to the pages (the page updates at least once a second)."""
TOKEN_HEADER = "X-Live-Token"


def _static(name: str) -> str:
    return (resources.files("ctc.live") / "static" / name).read_text(encoding="utf-8")


def page_html(title: str) -> str:
    """The page, every script and style inline."""
    page = _static("live.html")
    for mark, name in (("/*UPLOT_CSS*/", "uPlot.min.css"), ("/*LIVE_CSS*/", "live.css"),
                       ("/*UPLOT_JS*/", "uPlot.iife.min.js"), ("/*LIVE_JS*/", "live.js")):  # fmt: skip
        page = page.replace(mark, _static(name))
    return page.replace("{{TITLE}}", tornado.escape.xhtml_escape(title))


class _Authorised(tornado.web.RequestHandler):
    """A handler that answers 403 to a request without the token."""

    def initialize(self, server: LiveServer) -> None:
        self.server = server

    def prepare(self) -> None:
        if not self.server.authorised(
            self.get_query_argument("token", None) or self.request.headers.get(TOKEN_HEADER)
        ):
            self.set_status(403)
            self.finish("live view: a valid token is required (open the URL the command printed)\n")

    def set_default_headers(self) -> None:
        self.set_header("Cache-Control", "no-store")
        self.set_header("Referrer-Policy", "no-referrer")  # the token never leaves in a Referer
        self.set_header("X-Content-Type-Options", "nosniff")
        self.set_header("X-Frame-Options", "DENY")


class PageHandler(_Authorised):
    def get(self) -> None:
        self.set_header(
            "Content-Security-Policy",
            "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; img-src data:; "
            "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'",
        )
        self.set_header("Content-Type", "text/html; charset=utf-8")
        self.finish(self.server.page)


class StopHandler(_Authorised):
    def post(self) -> None:
        accepted = self.server.feed.request_stop("safe stop from the live view")
        if not accepted:
            self.set_status(409)
        self.finish({"accepted": accepted, "reason": self.server.feed.stop_requested})


class FeedSocket(tornado.websocket.WebSocketHandler):
    """One open page: it gets the topics it has not seen, never more than one message in flight."""

    def initialize(self, server: LiveServer) -> None:
        self.server = server
        self.sent: dict[str, float] = {}
        self.in_flight: asyncio.Future[Any] | None = None

    async def get(self, *args: Any, **kwargs: Any) -> None:
        if not self.server.authorised(self.get_query_argument("token", None)):
            self.set_status(403)
            self.finish("live view: a valid token is required\n")
            return
        await super().get(*args, **kwargs)

    def open(self, *args: str, **kwargs: str) -> None:
        self.set_nodelay(True)
        self.server.pages.add(self)
        self.server.push_to(self)

    def on_close(self) -> None:
        self.server.pages.discard(self)

    def on_message(self, message: str | bytes) -> None:
        """Pages send nothing; anything sent is ignored (the view is read-only)."""


class LiveServer:
    """Serves ``feed`` on ``address:port`` (0: any free port) until :meth:`close`."""

    def __init__(
        self,
        feed: LiveFeed,
        *,
        title: str,
        address: str = "127.0.0.1",
        port: int = 0,
        ssl_context: ssl.SSLContext | None = None,
        push_period_s: float = PUSH_PERIOD_S,
    ) -> None:
        self.feed = feed
        self.title = title
        self.token = secrets.token_urlsafe(24)
        self.address = address
        self.ssl_context = ssl_context
        self.push_period_s = push_period_s
        self.page = page_html(title)
        self.pages: set[FeedSocket] = set()
        self.cache = MessageCache()
        self.skipped = 0
        """Pushes skipped because a page's previous message was still being written."""
        self._sockets = tornado.netutil.bind_sockets(port, address, family=socket.AF_UNSPEC)
        self.port = int(self._sockets[0].getsockname()[1])
        self._loop: tornado.ioloop.IOLoop | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="live-view", daemon=True)

    @property
    def url(self) -> str:
        scheme = "https" if self.ssl_context is not None else "http"
        host = f"[{self.address}]" if ":" in self.address else self.address
        return f"{scheme}://{host}:{self.port}/?token={self.token}"

    def authorised(self, token: str | None) -> bool:
        return token is not None and hmac.compare_digest(token.encode(), self.token.encode())

    def start(self) -> LiveServer:
        self._thread.start()
        self._ready.wait(10.0)
        log.info("live view on %s", self.url)
        return self

    def close(self) -> None:
        loop = self._loop
        if loop is not None:
            loop.add_callback(loop.stop)
        self._thread.join(timeout=5.0)
        for sock in self._sockets:
            sock.close()

    # -- inside the server's thread ---------------------------------------------------------------
    def _serve(self) -> None:
        asyncio.set_event_loop(asyncio.new_event_loop())
        self._loop = tornado.ioloop.IOLoop.current()
        routes = [(r"/", PageHandler), (r"/ws", FeedSocket), (r"/stop", StopHandler)]
        app = tornado.web.Application([(path, h, {"server": self}) for path, h in routes])
        http = tornado.httpserver.HTTPServer(app, ssl_options=self.ssl_context, xheaders=False)
        http.add_sockets(self._sockets)
        tornado.ioloop.PeriodicCallback(self._push, self.push_period_s * 1000.0).start()
        self._ready.set()
        try:
            self._loop.start()
        finally:
            http.stop()
            for page in list(self.pages):
                page.close()
            self._loop.close(all_fds=False)

    def _push(self) -> None:
        if not self.pages:
            return
        texts = self.cache.texts(self.feed.snapshot())
        for page in list(self.pages):
            self.push_to(page, texts)

    def push_to(self, page: FeedSocket, texts: dict[str, tuple[float, str]] | None = None) -> None:
        """Send ``page`` the topics that changed since its last message, unless one is still in flight."""
        if page.in_flight is not None and not page.in_flight.done():
            self.skipped += 1
            return
        if texts is None:
            texts = self.cache.texts(self.feed.snapshot())
        changed = {t: (stamp, text) for t, (stamp, text) in texts.items() if page.sent.get(t) != stamp}
        body = ",".join(f"{json.dumps(t)}:{text}" for t, (_, text) in changed.items())
        message = f'{{"now":{time.time()!r},"topics":{{{body}}}}}'
        try:
            page.in_flight = page.write_message(message)
        except tornado.websocket.WebSocketClosedError:
            self.pages.discard(page)
            return
        page.sent.update({t: stamp for t, (stamp, _) in changed.items()})
