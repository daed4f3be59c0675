"""Constants, structures and error codes of Photron's PDC SDK (``PDCLIB``), as its headers define them.

Only what the driver uses. Types use explicit 32-bit widths: the SDK is built for Windows, where
``long`` and ``unsigned long`` are 32 bits.
"""

from __future__ import annotations

import ctypes

SUCCEEDED = 1
FAILED = 0

MAX_DEVICE = 64
MAX_LIST_NUMBER = 256
INTTYPE_G_ETHER = 2
"""Gigabit Ethernet interface code for ``PDC_DetectDevice``."""
DETECT_NORMAL = 0
"""Detect the camera at the given IP address only (no subnet search)."""
CHILD_NO = 1
"""Child (head) number of a single-head camera such as the SA1.1."""

EXIST_BITDEPTH = 35
"""``PDC_IsFunction`` code: the camera answers ``PDC_GetMaxBitDepth``."""
EXIST_SUPPORTED = 1
ERROR_NOT_SUPPORTED = 21
"""``PDC_ERROR_NOT_SUPPORTED``: a ``PDC_IsFunction`` failing with it means 'not supported' (PDCERROR.h)."""

# Status (PDC_GetStatus / PDC_SetStatus)
STATUS_LIVE = 0x00
STATUS_PLAYBACK = 0x01
STATUS_RECREADY = 0x02
STATUS_ENDLESS = 0x04
STATUS_REC = 0x08
STATUS_SAVE = 0x10
STATUS_NAMES = {
    STATUS_LIVE: "LIVE",
    STATUS_PLAYBACK: "PLAYBACK",
    STATUS_RECREADY: "RECREADY",
    STATUS_ENDLESS: "ENDLESS",
    STATUS_REC: "REC",
    STATUS_SAVE: "SAVE",
}

# Trigger modes (value << 24)
TRIGGER_MODES = {"start": 0 << 24, "center": 1 << 24, "end": 2 << 24, "random": 3 << 24, "manual": 4 << 24}
TRIGGER_NAMES = {code: name for name, code in TRIGGER_MODES.items()}

# External I/O modes
EXT_IN_TRIGGER_POSI = 0x08
EXT_IN_TRIGGER_NEGA = 0x09
EXT_OUT_TRIGGER_POSI = 0x05
"""A pulse at the trigger: starts the DAQ when the camera is the sync master."""
EXT_OUT_EXPOSE_POSI = 0x0D
"""High during each exposure: gates the intensifier and is the DAQ's frame clock."""

ERRORS = {
    0: "unknown error",
    2: "PDC library not initialised",
    3: "illegal device number",
    4: "illegal child (head) number",
    5: "illegal parameter value",
    6: "memory allocation failed",
    7: "already initialised",
    8: "device not found",
    9: "time out",
    10: "function failed",
    11: "function disabled in this camera state",
    12: "no recorded data in camera memory",
    13: "unknown frame number",
    14: "camera mode error",
    15: "not recording in endless mode",
    16: "file read failed",
    17: "file write failed",
    18: "image size error",
    19: "frame area error",
    20: "play mode error",
    21: "not supported by this camera",
    22: "frame not captured (dropped frame)",
    100: "SDK module load failed",
    101: "SDK module free failed",
    102: "SDK module already loaded",
    103: "SDK module not loaded",
    104: "device not yet detected",
    105: "too many device kinds",
    106: "initialisation failed",
    107: "device already opened",
    108: "device not opened",
    110: "only allowed in LIVE status",
    111: "only allowed in PLAYBACK status",
    113: "device not connected",
    114: "ICMP (ping) time out",
    200: "send error (network)",
    201: "receive error (network)",
    202: "clear error",
    203: "camera rejected the command",
    204: "compare data error",
    1109: "device busy",
    1110: "image acquisition error",
}


def error_meaning(code: int) -> str:
    """The SDK's description of ``code``, or a plain 'undocumented code'."""
    return ERRORS.get(code, "undocumented error code")


class DetectInfo(ctypes.Structure):
    """``PDC_DETECT_INFO``."""

    _pack_ = 4
    _fields_ = [
        ("m_nDeviceCode", ctypes.c_uint32),
        ("m_nTmpDeviceNo", ctypes.c_uint32),
        ("m_nInterfaceCode", ctypes.c_uint32),
    ]


class DetectNumInfo(ctypes.Structure):
    """``PDC_DETECT_NUM_INFO``."""

    _pack_ = 4
    _fields_ = [("m_nDeviceNum", ctypes.c_uint32), ("m_DetectInfo", DetectInfo * MAX_DEVICE)]


class FrameInfo(ctypes.Structure):
    """``PDC_FRAME_INFO``."""

    _pack_ = 4
    _fields_ = [
        ("m_nStart", ctypes.c_int32),
        ("m_nEnd", ctypes.c_int32),
        ("m_nTrigger", ctypes.c_int32),
        ("m_nTwoStageLowToHigh", ctypes.c_int32),
        ("m_nTwoStageHighToLow", ctypes.c_int32),
        ("m_nTwoStageTiming", ctypes.c_uint32),
        ("m_nEvent", ctypes.c_int32 * 10),
        ("m_nEventCount", ctypes.c_uint32),
        ("m_nRecordedFrames", ctypes.c_uint32),
    ]
