"""Write recordings in Photron's file format (``.cih``/``.cihx`` + ``.mraw``), as Photron's software does.

Used by the simulator to hand out recordings "saved by the camera software" and by the tests of the
importer. It is written independently of the reader in ``instruments/camera/mraw.py`` (the packing is
done here from the format's definition), so a bug in one is not mirrored in the other.

12-bit packing: 2 pixels in 3 bytes, ``b0 = p0 >> 4``, ``b1 = (p0 & 0xF) << 4 | p1 >> 8``,
``b2 = p1 & 0xFF``. 16-bit pixels are little-endian.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

CIHX_PREAMBLE = b"\x00\x01\x02\x03CIHX-BINARY-PREAMBLE\x00\xff\xfe" * 4
"""Stand-in for the binary block Photron puts before the XML of a ``.cihx``."""


def pack_12bit(frame: np.ndarray) -> bytes:
    """Pack 12-bit pixels, 2 per 3 bytes."""
    p = np.asarray(frame, dtype=np.uint16).reshape(-1)
    if p.size % 2:
        raise ValueError("12-bit packing needs an even number of pixels")
    p0, p1 = p[0::2], p[1::2]
    out = np.empty((p0.size, 3), dtype=np.uint8)
    out[:, 0] = p0 >> 4
    out[:, 1] = ((p0 & 0xF) << 4) | (p1 >> 8)
    out[:, 2] = p1 & 0xFF
    return out.tobytes()


def _cih_text(fields: dict[str, object]) -> str:
    lines = ["#Camera Information Header"] + [f"{k} : {v}" for k, v in fields.items()] + ["", "END"]
    return "\n".join(lines) + "\n"


def _cihx_bytes(f: dict[str, object]) -> bytes:
    xml = f"""<?xml version="1.0" encoding="UTF-8" standalone="yes"?>
<cih>
 <fileInfo><date>2018/03/14</date><time>12:00:00</time></fileInfo>
 <deviceInfo><deviceName>{f["Camera Type"]}</deviceName></deviceInfo>
 <recordInfo>
  <recordRate>{f["Record Rate(fps)"]}</recordRate>
  <shutterSpeed>{f["Shutter Speed(s)"]}</shutterSpeed>
 </recordInfo>
 <frameInfo>
  <totalFrame>{f["Total Frame"]}</totalFrame>
  <recordedFrame>{f["Original Total Frame"]}</recordedFrame>
  <startFrame>{f["Start Frame"]}</startFrame>
 </frameInfo>
 <imageDataInfo>
  <resolution><width>{f["Image Width"]}</width><height>{f["Image Height"]}</height></resolution>
  <colorInfo><type>{f["Color Type"]}</type><bit>{f["Color Bit"]}</bit></colorInfo>
  <effectiveBit><depth>{f["EffectiveBit Depth"]}</depth><side>{f["EffectiveBit Side"]}</side></effectiveBit>
 </imageDataInfo>
 <imageFileInfo><fileFormat>{f["File Format"]}</fileFormat></imageFileInfo>
</cih>
"""
    return CIHX_PREAMBLE + xml.encode("utf-8")


def write_recording(
    base: str | Path,
    frames: Iterable[np.ndarray],
    *,
    color_bit: int = 12,
    header: str = "cihx",
    frame_rate_hz: float = 10000,
    shutter: str = "1/20000",
    effective_bit_depth: int | None = None,
    effective_bit_side: str = "Lower",
    start_frame: int = 0,
    camera_type: str = "FASTCAM SA1.1 model 675K-M1",
    header_overrides: dict[str, object] | None = None,
) -> Path:
    """Write ``frames`` (an iterable of (rows, cols) or (n, rows, cols) arrays) as ``base.mraw`` plus a
    ``base.cih``/``base.cihx`` header; returns the header path. ``header_overrides`` replaces header
    fields by their ``.cih`` key (e.g. ``{"Total Frame": 99}``) to make inconsistent recordings.
    """
    base = Path(base)
    count, shape = 0, None
    side_shift = 0
    eff = effective_bit_depth or (12 if color_bit == 16 else color_bit)
    if color_bit == 16 and effective_bit_side.lower() == "higher":
        side_shift = 16 - eff
    with open(base.with_suffix(".mraw"), "wb") as out:
        for block in frames:
            block = np.asarray(block)
            for frame in block.reshape(-1, *block.shape[-2:]):
                shape = frame.shape
                if color_bit == 8:
                    out.write(frame.astype(np.uint8).tobytes())
                elif color_bit == 16:
                    out.write((frame.astype(np.uint16) << side_shift).astype("<u2").tobytes())
                else:
                    out.write(pack_12bit(frame))
                count += 1
    if shape is None:
        raise ValueError("no frames to write")
    fields: dict[str, object] = {
        "Camera Type": camera_type,
        "Record Rate(fps)": frame_rate_hz,
        "Shutter Speed(s)": shutter,
        "Total Frame": count,
        "Start Frame": start_frame,
        "Original Total Frame": count,
        "Image Width": shape[1],
        "Image Height": shape[0],
        "Color Type": "Mono",
        "Color Bit": color_bit,
        "File Format": "MRaw",
        "EffectiveBit Depth": eff,
        "EffectiveBit Side": effective_bit_side,
    }
    fields.update(header_overrides or {})
    if header == "cih":
        path = base.with_suffix(".cih")
        path.write_text(_cih_text(fields), encoding="utf-8")
    else:
        path = base.with_suffix(".cihx")
        path.write_bytes(_cihx_bytes(fields))
    return path
