"""Photron MRAW recordings (saved by Photron's own software): header reader, frame reader, importer.

A recording is a header beside a headerless ``.mraw`` of row-major frames:

- ``.cih``: text lines ``Key : Value`` (e.g. ``Total Frame : 20000``, ``Color Bit : 12``);
- ``.cihx``: a binary preamble, then an XML document ``<cih>...</cih>``.

Pixels are 8 or 16 bits (little-endian), or 12 bits packed as 3 bytes per 2 pixels
(``p0 = b0 << 4 | b1 >> 4``, ``p1 = (b1 & 0xF) << 8 | b2``). In 16-bit files with
``EffectiveBit Side : Higher`` the significant bits are the top ones and are shifted down here.

:func:`import_mraw` streams a recording chunk by chunk into the run-file format (never the whole
recording in memory), after checking the ``.mraw`` size against the frame count, size and bit depth
of the header: a truncated or inconsistent recording is refused with the numbers.
"""

from __future__ import annotations

import logging
import math
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from foundation.errors import CtcError
from foundation.runfile import RunWriter

log = logging.getLogger(__name__)


class MrawError(CtcError):
    """A Photron recording that cannot be read as its header describes."""


@dataclass(frozen=True)
class MrawHeader:
    """What the ``.cih``/``.cihx`` header says about the recording."""

    path: Path
    frame_count: int
    width: int
    height: int
    color_bit: int
    """Bits per pixel in the ``.mraw`` file: 8, 12 (packed) or 16."""
    effective_bit_depth: int
    effective_bit_side: str
    """``lower`` or ``higher``: where the significant bits sit in a 16-bit pixel."""
    record_rate_hz: float
    shutter_s: float
    start_frame: int = 0
    original_total_frames: int = 0
    camera_type: str = ""
    color_type: str = "mono"
    file_format: str = "mraw"
    text: str = ""
    """The header as read (kept with the imported run)."""

    @property
    def frame_bytes(self) -> int:
        return self.width * self.height * self.color_bit // 8

    @property
    def mraw_path(self) -> Path:
        return self.path.with_suffix(".mraw")

    @property
    def run_bit_depth(self) -> int:
        """Bit depth of the imported frames in the run file (8, 12 or 16)."""
        if self.color_bit == 8:
            return 8
        return 12 if self.effective_bit_depth <= 12 else 16


# -- header parsing ------------------------------------------------------------------------------
def _number(key: str, text: str | None, path: Path) -> float:
    """A header number: ``20000``, ``1.5e-5`` or a fraction such as ``1/20000``."""
    if text is None or not str(text).strip():
        raise MrawError(f"{path}: header has no {key}")
    value = str(text).strip()
    try:
        number = float(Fraction(value)) if "/" in value else float(value)
    except (ValueError, ZeroDivisionError) as exc:
        raise MrawError(f"{path}: header {key} = {value!r} is not a number") from exc
    if not math.isfinite(number):
        raise MrawError(f"{path}: header {key} = {value!r} must be a finite number")
    return number


def _integer(key: str, text: str | None, path: Path) -> int:
    value = _number(key, text, path)
    if value != int(value):
        raise MrawError(f"{path}: header {key} = {text!r} is not a whole number")
    return int(value)


def _read_cih(path: Path) -> tuple[dict[str, str], str]:
    text = path.read_bytes().decode("utf-8", errors="replace")
    fields: dict[str, str] = {}
    for line in text.splitlines():
        if line.startswith("#") or " : " not in line:
            continue
        key, _, value = line.partition(" : ")
        fields[key.strip()] = value.strip()
    keys = {
        "frame_count": "Total Frame",
        "width": "Image Width",
        "height": "Image Height",
        "color_bit": "Color Bit",
        "effective_bit_depth": "EffectiveBit Depth",
        "effective_bit_side": "EffectiveBit Side",
        "record_rate_hz": "Record Rate(fps)",
        "shutter_s": "Shutter Speed(s)",
        "start_frame": "Start Frame",
        "original_total_frames": "Original Total Frame",
        "camera_type": "Camera Type",
        "color_type": "Color Type",
        "file_format": "File Format",
    }
    return {name: fields[key] for name, key in keys.items() if key in fields}, text


def _read_cihx(path: Path) -> tuple[dict[str, str], str]:
    raw = path.read_bytes()
    start, end = raw.find(b"<cih>"), raw.rfind(b"</cih>")
    if start < 0 or end < start:
        raise MrawError(f"{path}: no <cih>...</cih> XML header found")
    xml = raw[start : end + len(b"</cih>")]
    if b"<!DOCTYPE" in raw[:end] or b"<!ENTITY" in raw[:end]:
        raise MrawError(f"{path}: refusing an XML header with DOCTYPE/ENTITY declarations")
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise MrawError(f"{path}: the XML header is not well formed ({exc})") from exc
    paths = {
        "frame_count": "frameInfo/totalFrame",
        "start_frame": "frameInfo/startFrame",
        "original_total_frames": "frameInfo/recordedFrame",
        "width": "imageDataInfo/resolution/width",
        "height": "imageDataInfo/resolution/height",
        "color_bit": "imageDataInfo/colorInfo/bit",
        "color_type": "imageDataInfo/colorInfo/type",
        "effective_bit_depth": "imageDataInfo/effectiveBit/depth",
        "effective_bit_side": "imageDataInfo/effectiveBit/side",
        "record_rate_hz": "recordInfo/recordRate",
        "shutter_s": "recordInfo/shutterSpeed",
        "camera_type": "deviceInfo/deviceName",
        "file_format": "imageFileInfo/fileFormat",
    }
    fields = {}
    for name, xpath in paths.items():
        node = root.find(xpath)
        if node is not None and node.text is not None:
            fields[name] = node.text.strip()
    return fields, xml.decode("utf-8", errors="replace")


def read_header(path: str | Path) -> MrawHeader:
    """Parse a ``.cih`` or ``.cihx`` header and check that it describes a readable recording."""
    path = Path(path)
    if not path.exists():
        raise MrawError(f"no recording header at {path}")
    if path.suffix.lower() == ".cih":
        fields, text = _read_cih(path)
    elif path.suffix.lower() == ".cihx":
        fields, text = _read_cihx(path)
    else:
        raise MrawError(f"{path}: expected a .cih or .cihx header, got {path.suffix!r}")
    color_bit = _integer("Color Bit", fields.get("color_bit"), path)
    header = MrawHeader(
        path=path,
        frame_count=_integer("Total Frame", fields.get("frame_count"), path),
        width=_integer("Image Width", fields.get("width"), path),
        height=_integer("Image Height", fields.get("height"), path),
        color_bit=color_bit,
        effective_bit_depth=_integer(
            "EffectiveBit Depth", fields.get("effective_bit_depth", str(color_bit)), path
        ),
        effective_bit_side=fields.get("effective_bit_side", "lower").lower(),
        record_rate_hz=_number("Record Rate(fps)", fields.get("record_rate_hz"), path),
        shutter_s=_number("Shutter Speed(s)", fields.get("shutter_s"), path),
        start_frame=_integer("Start Frame", fields.get("start_frame", "0"), path),
        original_total_frames=_integer(
            "Original Total Frame", fields.get("original_total_frames", "0"), path
        ),
        camera_type=fields.get("camera_type", ""),
        color_type=fields.get("color_type", "mono").lower(),
        file_format=fields.get("file_format", "mraw").lower(),
        text=text,
    )
    _check_header(header)
    return header


def _colour_refusal(color_type: str) -> str:
    """Why a non-monochrome recording is refused, and what is supported instead."""
    supported = "only monochrome recordings (Color Type = Mono) can be imported"
    if color_type.startswith("raw"):
        return (
            f"{supported}. A Raw recording is a colour sensor's unprocessed output: each pixel sits "
            "behind a red, green or blue filter of a Bayer mosaic, so its counts are not comparable "
            "with its neighbours' and it is not imported as counts (no demosaicing is done here); "
            "record with a monochrome camera, or save the recording as monochrome in Photron's software"
        )
    return f"{supported}; a colour recording would need a conversion to intensity that is not done here"


def _check_header(h: MrawHeader) -> None:
    where = str(h.path)
    if h.file_format != "mraw":
        raise MrawError(f"{where}: File Format = {h.file_format!r}; only MRaw recordings can be imported")
    if not h.color_type.startswith("mono"):
        raise MrawError(f"{where}: Color Type = {h.color_type!r}; {_colour_refusal(h.color_type)}")
    if h.color_bit not in (8, 12, 16):
        raise MrawError(f"{where}: Color Bit = {h.color_bit}; must be 8, 12 or 16")
    if not 1 <= h.effective_bit_depth <= h.color_bit:
        raise MrawError(
            f"{where}: EffectiveBit Depth = {h.effective_bit_depth}; must be 1..Color Bit = {h.color_bit}"
        )
    if h.effective_bit_side not in ("lower", "higher"):
        raise MrawError(f"{where}: EffectiveBit Side = {h.effective_bit_side!r}; must be Lower or Higher")
    if h.width <= 0 or h.height <= 0:
        raise MrawError(f"{where}: image size {h.width}x{h.height} must be positive")
    if h.frame_count <= 0:
        raise MrawError(f"{where}: Total Frame = {h.frame_count}; the recording is empty")
    if h.color_bit == 12 and (h.width * h.height) % 2:
        raise MrawError(f"{where}: 12-bit packing needs an even pixel count, got {h.width}x{h.height}")
    if h.record_rate_hz <= 0:
        raise MrawError(f"{where}: Record Rate(fps) = {h.record_rate_hz:g} must be positive")
    if h.shutter_s <= 0:
        raise MrawError(f"{where}: Shutter Speed(s) = {h.shutter_s:g} must be positive")


def check_mraw_size(header: MrawHeader) -> None:
    """Refuse a ``.mraw`` whose size does not match the header (truncated or inconsistent)."""
    mraw = header.mraw_path
    if not mraw.exists():
        raise MrawError(f"{header.path}: the frame file {mraw.name} is missing")
    size = mraw.stat().st_size
    expected = header.frame_count * header.frame_bytes
    if size == expected:
        return
    frames = size / header.frame_bytes
    what = "truncated" if size < expected else "longer than its header says"
    raise MrawError(
        f"{mraw} is {what}: {size} bytes = {frames:.2f} frames of {header.width}x{header.height} at "
        f"{header.color_bit} bit, but the header says Total Frame = {header.frame_count} ({expected} bytes)"
    )


# -- frames --------------------------------------------------------------------------------------
def unpack_12bit(data: np.ndarray) -> np.ndarray:
    """Photron 12-bit packing (3 bytes per 2 pixels) -> uint16 pixels."""
    triples = data.reshape(-1, 3).astype(np.uint16)
    out = np.empty((triples.shape[0], 2), dtype=np.uint16)
    out[:, 0] = (triples[:, 0] << 4) | (triples[:, 1] >> 4)
    out[:, 1] = ((triples[:, 1] & 0xF) << 8) | triples[:, 2]
    return out.reshape(-1)


def iter_frames(header: MrawHeader, chunk_frames: int = 256) -> Iterator[np.ndarray]:
    """Frames of the recording in chunks ``(n, height, width)`` uint16, reading the file sequentially."""
    check_mraw_size(header)
    chunk_frames = max(1, int(chunk_frames))
    buffer = bytearray(chunk_frames * header.frame_bytes)
    shift = header.color_bit - header.effective_bit_depth if header.effective_bit_side == "higher" else 0
    with open(header.mraw_path, "rb") as f:
        done = 0
        while done < header.frame_count:
            n = min(chunk_frames, header.frame_count - done)
            view = memoryview(buffer)[: n * header.frame_bytes]
            got = f.readinto(view)
            if got != len(view):
                raise MrawError(
                    f"{header.mraw_path}: ended at frame {done + got // header.frame_bytes} while reading"
                )
            raw = np.frombuffer(view, dtype=np.uint8)
            if header.color_bit == 8:
                pixels = raw.astype(np.uint16)
            elif header.color_bit == 16:
                pixels = raw.view("<u2").astype(np.uint16)
            else:
                pixels = unpack_12bit(raw)
            if shift:
                pixels = pixels >> shift
            yield pixels.reshape(n, header.height, header.width)
            done += n


def import_mraw(
    header_path: str | Path,
    out_path: str | Path,
    *,
    view_angle_deg: float | None = None,
    kind: str = "unforced",
    chunk_frames: int = 256,
    rig_toml: str = "",
    overwrite: bool = False,
) -> dict:
    """Import a Photron recording into a run file; returns a summary (frames, size, bit depth, path).

    Frame times are ``(start_frame + i) / record_rate`` relative to the camera trigger (attribute
    ``frame_time_origin``); :func:`analysis.frame_times.frame_times` replaces them by DAQ times when
    the run also has exposure pulses.
    """
    header = read_header(header_path)
    check_mraw_size(header)
    limit = 2**header.effective_bit_depth
    with RunWriter(
        out_path, kind, view_angle_deg=view_angle_deg, rig_toml=rig_toml, overwrite=overwrite
    ) as run:
        run.create_frames(header.height, header.width, header.run_bit_depth)
        run.set_attrs(
            "camera",
            source="mraw import",
            source_header=str(header.path),
            mraw_header=header.text,
            camera_model=header.camera_type,
            frame_rate_hz=header.record_rate_hz,
            shutter_s=header.shutter_s,
            cols=header.width,
            rows=header.height,
            frame_count=header.frame_count,
            start_frame=header.start_frame,
            frame_time_origin="camera trigger",
        )
        done = 0
        for frames in iter_frames(header, chunk_frames):
            peak = int(frames.max())
            if peak >= limit:
                raise MrawError(
                    f"{header.mraw_path}: a pixel of frames {done}..{done + len(frames) - 1} is {peak}, "
                    "above the "
                    f"header's EffectiveBit Depth = {header.effective_bit_depth} (wrong bit depth or side?)"
                )
            times = (header.start_frame + done + np.arange(len(frames))) / header.record_rate_hz
            run.append_frames(frames, times)
            done += len(frames)
        run.log_event(f"imported {done} frames from {header.path.name}")
    log.info("imported %d frames from %s into %s", done, header.path, out_path)
    return {
        "out": str(out_path),
        "frames": done,
        "image_shape": [header.height, header.width],
        "bit_depth": header.run_bit_depth,
        "frame_rate_hz": header.record_rate_hz,
        "source": str(header.path),
    }
