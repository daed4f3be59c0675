"""A grey-scale PNG of a camera frame for the live view (PNG specification, ISO/IEC 15948: IHDR, IDAT, IEND)."""

from __future__ import annotations

import struct
import zlib

import numpy as np

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _chunk(tag: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)


def gray_png(image_u8: np.ndarray) -> bytes:
    """``image_u8`` (rows, cols) of uint8 as an 8-bit grey-scale PNG (every row filter type 0)."""
    image = np.ascontiguousarray(image_u8, dtype=np.uint8)
    rows, cols = image.shape
    raw = np.hstack([np.zeros((rows, 1), np.uint8), image]).tobytes()
    header = struct.pack(">IIBBBBB", cols, rows, 8, 0, 0, 0, 0)
    return (
        PNG_SIGNATURE
        + _chunk(b"IHDR", header)
        + _chunk(b"IDAT", zlib.compress(raw, 6))
        + _chunk(b"IEND", b"")
    )


def display_image(frame: np.ndarray, max_side_px: int = 320) -> np.ndarray:
    """``frame`` reduced by whole steps to at most ``max_side_px`` a side, stretched to 8 bits between its
    0.5th and 99.8th percentiles (so a few hot pixels do not darken the picture)."""
    step = max(1, int(np.ceil(max(frame.shape) / max_side_px)))
    small = np.asarray(frame[::step, ::step], dtype=np.float64)
    low, high = np.percentile(small, [0.5, 99.8]) if small.size else (0.0, 1.0)
    scale = 255.0 / (high - low) if high > low else 0.0
    return np.clip((small - low) * scale, 0, 255).astype(np.uint8)
