"""sensor_msgs/Image and CameraInfo messages to arrays and intrinsics.

Colour: rgb8, bgr8, rgba8, bgra8, mono8 -> uint8 RGB. Depth: 16UC1 / mono16 (stored
units: millimetres unless the driver says otherwise, e.g. the librealsense SDK's
depth units; 0 = none) and 32FC1 (metres) -> float32 metres, NaN where no depth.
Row padding (`step`) and `is_bigendian` are honoured. CameraInfo from ROS 2 (`k`,
`d`, `p`) and ROS 1 (`K`, `D`, `P`) alike; K from P where a driver fills only P.
"""

from __future__ import annotations

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics

# encoding -> (bytes per pixel, channel indices giving R, G, B)
COLOR_ENCODINGS = {
    "rgb8": (3, (0, 1, 2)),
    "rgba8": (4, (0, 1, 2)),
    "bgr8": (3, (2, 1, 0)),
    "bgra8": (4, (2, 1, 0)),
    "mono8": (1, (0, 0, 0)),
}
# encoding -> numpy dtype without byte order; integer encodings store depth units.
DEPTH_ENCODINGS = {"16UC1": "u2", "mono16": "u2", "32FC1": "f4"}
MILLIMETRE = 0.001


def stamp_ns(header) -> int:
    return int(header.stamp.sec) * 10**9 + int(header.stamp.nanosec)


def _pixel_rows(msg, bytes_per_pixel: int, where: str) -> np.ndarray:
    """uint8 [H, W*bpp] view of an Image's data, row padding (`step`) removed."""
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    row_bytes = width * bytes_per_pixel
    if height <= 0 or width <= 0:
        raise BadInputError(f"{where}: image is {width}x{height}; it holds no pixels")
    if step < row_bytes:
        raise BadInputError(f"{where}: step {step} is shorter than a row of {width} px x {bytes_per_pixel} B; the image header is corrupt")
    if len(msg.data) != step * height:
        raise BadInputError(
            f"{where}: data holds {len(msg.data)} bytes but height {height} x step {step} = {step * height}; the image is corrupt or truncated"
        )
    return np.frombuffer(msg.data, dtype=np.uint8).reshape(height, step)[:, :row_bytes]


def decode_color(msg, where: str) -> np.ndarray:
    """uint8 RGB [H, W, 3] of a sensor_msgs/Image in a supported colour encoding."""
    if msg.encoding not in COLOR_ENCODINGS:
        raise BadInputError(
            f"{where}: colour encoding {msg.encoding!r} is not supported (use one of {', '.join(COLOR_ENCODINGS)}); convert the topic first"
        )
    channels, rgb = COLOR_ENCODINGS[msg.encoding]
    pixels = _pixel_rows(msg, channels, where).reshape(int(msg.height), int(msg.width), channels)
    if channels == 1:
        return np.repeat(pixels, 3, axis=2)
    # Slices, not a fancy index: a copy at memory speed (the frame owns its pixels).
    ordered = pixels[:, :, :3] if rgb == (0, 1, 2) else pixels[:, :, 2::-1]
    return ordered.copy(order="C")


def decode_depth_m(msg, where: str, units_m: float = MILLIMETRE) -> np.ndarray:
    """float32 metres [H, W] of a depth sensor_msgs/Image, NaN where there is no depth.

    `units_m`: metres per stored unit of the integer encodings (0.001: millimetres,
    REP 118)."""
    if msg.encoding not in DEPTH_ENCODINGS:
        raise BadInputError(
            f"{where}: depth encoding {msg.encoding!r} is not supported (use 16UC1 millimetres or 32FC1 metres)"
        )
    kind = DEPTH_ENCODINGS[msg.encoding]
    dtype = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    rows = _pixel_rows(msg, dtype.itemsize, where)
    values = np.ascontiguousarray(rows).view(dtype).reshape(int(msg.height), int(msg.width))
    depth = values.astype(np.float32)
    if kind == "u2":
        if units_m == MILLIMETRE:
            depth /= np.float32(1000.0)  # divide, as geometry.depth_mm_u16_to_m does: same floats
        else:
            depth *= np.float32(units_m)
    depth[~(np.isfinite(depth) & (depth > 0))] = np.nan
    return depth


def _field(msg, name: str):
    """A CameraInfo field by its ROS 2 name (`k`) or its ROS 1 name (`K`)."""
    value = getattr(msg, name, None)
    return getattr(msg, name.upper()) if value is None else value


def intrinsics_from_camera_info(msg) -> CameraIntrinsics:
    """Intrinsics from K, or from P's left 3x3 where K is all zeros (some drivers fill only P)."""
    k = [float(x) for x in _field(msg, "k")]
    p = [float(x) for x in _field(msg, "p")]
    if not any(k) and len(p) == 12 and any(p):
        k = p[0:3] + p[4:7] + p[8:11]
    return CameraIntrinsics.from_K(k, int(msg.width), int(msg.height), [float(x) for x in _field(msg, "d")])


def distortion_model(msg) -> str:
    return str(getattr(msg, "distortion_model", "") or "")
