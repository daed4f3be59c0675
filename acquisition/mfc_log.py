"""MFC readings through a run: gathered by the interlock thread, written by the recording thread.

Each MFC gets ``/mfc/<name>`` rows ``(time_s, mass_flow_slpm, setpoint_slpm)`` (NaN for a failed poll).
"""

from __future__ import annotations

import math
import threading

import numpy as np

from foundation.runfile import RunWriter
from instruments.mfc import MFCReading


class MfcLog:
    """MFC readings gathered by the interlock thread, written into the run by the recording thread."""

    def __init__(self) -> None:
        self._rows: dict[str, list[tuple[float, float, float]]] = {}
        self._lock = threading.Lock()

    def add(self, time_s: float, readings: dict[str, MFCReading | None]) -> None:
        with self._lock:
            for name, reading in readings.items():
                if reading is None:
                    row = (time_s, math.nan, math.nan)
                else:
                    setpoint = reading.setpoint_slpm
                    row = (time_s, reading.mass_flow_slpm, math.nan if setpoint is None else setpoint)
                self._rows.setdefault(name, []).append(row)

    def drain_into(self, writer: RunWriter) -> None:
        with self._lock:
            rows, self._rows = self._rows, {}
        for name, values in rows.items():
            path = f"mfc/{name}"
            with writer.locked() as f:
                missing = path not in f
            if missing:
                writer.create_growing(
                    path,
                    (3,),
                    np.float64,
                    "s, SLPM, SLPM",
                    chunk_rows=256,
                    columns="time_s, mass_flow_slpm, setpoint_slpm",
                )
            writer.append(path, np.asarray(values))
