"""The live feed and the live view's server without a browser: bounded histories, the token on every
route, the listening address, the frame's PNG."""

from __future__ import annotations

import json
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest

from ctc.cli.main import main
from ctc.live.png import gray_png
from ctc.live.server import TOKEN_HEADER, LiveServer
from foundation.errors import ConfigError
from foundation.live_feed import LiveFeed


def test_a_history_keeps_its_newest_entries_and_a_snapshot_is_a_copy():
    feed = LiveFeed(history=3)
    for i in range(5):
        feed.append("tuning", i)
    feed.set("mfc", {"air1": 1.0})
    snap = feed.snapshot()
    assert snap.history["tuning"] == [2, 3, 4] and snap.latest["tuning"][1] == 4
    feed.append("tuning", 5)
    assert snap.history["tuning"] == [2, 3, 4] and feed.snapshot().version == snap.version + 1


def test_the_safe_stop_reaches_its_handler_once():
    feed = LiveFeed()
    assert not feed.request_stop("early")  # nothing to stop yet
    calls: list[str] = []
    feed.on_stop(calls.append)
    assert feed.request_stop("page") and feed.request_stop("page again")
    assert calls == ["page"] and feed.stop_requested == "page"


@pytest.fixture(scope="module")
def server():
    feed = LiveFeed()
    feed.on_stop(lambda reason: None)
    live = LiveServer(feed, title="t").start()
    yield live
    live.close()


def _status(url: str, method: str = "GET", headers: dict | None = None) -> int:
    request = urllib.request.Request(
        url, method=method, headers=headers or {}, data=b"" if method == "POST" else None
    )
    try:
        with urllib.request.urlopen(request, timeout=5) as reply:
            return reply.status
    except urllib.error.HTTPError as exc:
        return exc.code


def test_every_route_refuses_a_request_without_the_token(server):
    base = f"http://127.0.0.1:{server.port}"
    assert server.url.startswith("http://127.0.0.1:") and len(server.token) >= 32
    assert _status(f"{base}/") == 403
    assert _status(f"{base}/?token=wrong") == 403
    assert _status(f"{base}/ws") == 403
    assert _status(f"{base}/ws?token=wrong", headers={"Connection": "Upgrade", "Upgrade": "websocket"}) == 403
    assert _status(f"{base}/stop", "POST") == 403
    assert server.feed.stop_requested is None
    assert _status(server.url) == 200
    assert _status(f"{base}/stop", "POST", {TOKEN_HEADER: server.token}) == 200
    assert server.feed.stop_requested == "safe stop from the live view"


def test_the_page_fetches_nothing_from_elsewhere(server):
    with urllib.request.urlopen(server.url, timeout=5) as reply:
        page = reply.read().decode()
        policy = reply.headers["Content-Security-Policy"]
    assert "uPlot" in page and 'src="http' not in page and "<script src" not in page
    assert "default-src 'none'" in policy


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--live-address", "0.0.0.0"], "--live-address 0.0.0.0: the live view listens on 127.0.0.1 only"),
        (["--live-cert", "pyproject.toml"], "--live-cert and --live-key: give both"),
    ],
)
def test_a_refused_address_is_one_line_naming_the_option(capsys, options, message):
    assert main(["monitor", "--sim", "--duration-s", "1", *options]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("ctc: error:")]
    assert len(errors) == 1 and message in errors[0]


def test_the_frame_png_decodes_to_the_same_pixels():
    image = (np.arange(48 * 64, dtype=np.uint32).reshape(48, 64) % 251).astype(np.uint8)
    decoded = cv2.imdecode(np.frombuffer(gray_png(image), np.uint8), cv2.IMREAD_UNCHANGED)
    assert decoded.shape == image.shape and np.array_equal(decoded, image)


def test_a_topic_message_carries_its_stamp_and_value(server):
    from ctc.live.message import MessageCache

    server.feed.set("step", {"name": "air on", "number": 3})
    texts = MessageCache().texts(server.feed.snapshot())
    assert json.loads(texts["step"][1])["value"] == {"name": "air on", "number": 3}


def test_a_remote_address_is_served_over_tls_with_the_token(tmp_path):
    import argparse
    import ssl
    import subprocess

    from ctc.cli.live_options import tls_context
    from foundation.config import default_sim_rig

    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=127.0.0.1",
                    "-keyout", str(key), "-out", str(cert)], check=True, capture_output=True)  # fmt: skip
    rig = default_sim_rig()
    args = argparse.Namespace(live_address="0.0.0.0", live_cert=cert, live_key=key)
    with pytest.raises(ConfigError, match="allow_remote = true"):
        tls_context(args, rig)
    rig.live_view.allow_remote = True
    context = tls_context(args, rig)
    live = LiveServer(LiveFeed(), title="t", address="127.0.0.1", ssl_context=context).start()
    try:
        assert live.url.startswith("https://")
        client = ssl.create_default_context(cafile=str(cert))
        client.check_hostname = False
        with urllib.request.urlopen(live.url, timeout=5, context=client) as reply:
            assert reply.status == 200
        with pytest.raises(urllib.error.HTTPError, match="403"):
            urllib.request.urlopen(live.url.split("?")[0], timeout=5, context=client)
    finally:
        live.close()
