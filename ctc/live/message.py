"""The live feed's topics as the page draws them: one JSON text per topic, made once per change.

Plain topics pass as they are. Three are reduced here, in the server's thread, never in the control
loop: ``pressure`` (the last block's traces, decimated, and their amplitude spectra), ``frame`` (a small
PNG of the camera's last frame and the frame's histogram) and ``tuning`` (the records so far).
"""

from __future__ import annotations

import base64
import json
import math
from typing import Any

import numpy as np

from ctc.live.png import display_image, gray_png
from foundation.live_feed import FeedSnapshot

TRACE_POINTS = 600
"""Points per pressure trace drawn."""
TRACE_SAMPLES = 4096
"""The last samples of a block that the traces show."""
SPECTRUM_SAMPLES = 16384
"""The last samples of a block whose spectrum is shown."""
SPECTRUM_MAX_HZ = 3000.0
HISTOGRAM_BINS = 64


def _plain(value: Any) -> Any:
    """JSON-ready: mappings with string keys, lists, finite floats (NaN and infinities as None)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return _plain(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return value


def pressure_view(block: dict[str, Any]) -> dict[str, Any]:
    """Traces (ms, Pa) of the last :data:`TRACE_SAMPLES` and amplitude spectra (Hz, Pa) of a block."""
    pressure = np.asarray(block["pressure_pa"], dtype=np.float64)
    rate = float(block["sample_rate_hz"])
    names = list(block["sensors"])[: pressure.shape[1]]
    tail = pressure[-TRACE_SAMPLES:]
    step = max(1, len(tail) // TRACE_POINTS)
    traces = tail[::step]
    time_ms = np.arange(len(traces)) * step / rate * 1000.0
    spec = pressure[-SPECTRUM_SAMPLES:]
    spec = spec - spec.mean(axis=0)
    window = np.hanning(len(spec))
    amplitude = 2.0 * np.abs(np.fft.rfft(spec * window[:, None], axis=0)) / max(window.sum(), 1e-12)
    freq = np.fft.rfftfreq(len(spec), 1.0 / rate)
    keep = freq <= SPECTRUM_MAX_HZ
    freq, amplitude = freq[keep], amplitude[keep]
    bins = max(1, len(freq) // TRACE_POINTS)
    if bins > 1:  # the peak of each group of bins: a narrow line stays visible
        n = len(freq) // bins * bins
        freq = freq[:n].reshape(-1, bins).mean(axis=1)
        amplitude = amplitude[:n].reshape(-1, bins, amplitude.shape[1]).max(axis=1)
    return {
        "sensors": names,
        "sample_rate_hz": rate,
        "time_ms": np.round(time_ms, 4),
        "traces_pa": np.round(traces.T, 2),
        "freq_hz": np.round(freq, 2),
        "spectrum_pa": np.round(amplitude.T, 3),
    }


def frame_view(frame: dict[str, Any]) -> dict[str, Any]:
    """A PNG (base64) of the frame for display and the frame's histogram of counts."""
    image = np.asarray(frame["image"])
    top = max(float(image.max()), 1.0) if image.size else 1.0
    counts, edges = np.histogram(image, bins=HISTOGRAM_BINS, range=(0.0, top))
    return {
        "png": base64.b64encode(gray_png(display_image(image))).decode("ascii"),
        "shape": list(image.shape),
        "hist_counts": counts,
        "hist_edges": np.round(edges, 1),
        "run": frame.get("run"),
        "done": frame.get("done"),
        "total": frame.get("total"),
    }


REDUCED = {"pressure": pressure_view, "frame": frame_view}


class MessageCache:
    """Each topic's JSON text, kept until the topic changes (a topic is reduced once per change)."""

    def __init__(self) -> None:
        self._texts: dict[str, tuple[float, str]] = {}

    def texts(self, snapshot: FeedSnapshot) -> dict[str, tuple[float, str]]:
        """``topic -> (stamp, JSON text)`` for every topic of ``snapshot``."""
        out: dict[str, tuple[float, str]] = {}
        for topic, (stamp, value) in snapshot.latest.items():
            cached = self._texts.get(topic)
            if cached is None or cached[0] != stamp:
                if topic in snapshot.history:
                    value = snapshot.history[topic]
                value = REDUCED[topic](value) if topic in REDUCED else value
                cached = (stamp, json.dumps({"stamp": stamp, "value": _plain(value)}, allow_nan=False))
                self._texts[topic] = cached
            out[topic] = cached
        return out
