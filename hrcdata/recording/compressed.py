"""sensor_msgs/CompressedImage colour and compressedDepth messages to arrays, and back.

Colour (`.../image_raw/compressed`): `format` as image_transport writes it,
`"<encoding>; <jpeg|png> compressed <order>"` (`"rgb8; jpeg compressed bgr8"`), or just
`"jpeg"` / `"png"` (older drivers). `<order>` is the channel order of the image that was
encoded; OpenCV encodes and decodes as BGR, so a `bgr8` (the default) file holds true
colours and a `rgb8` one holds them swapped. Decoded to uint8 RGB [H, W, 3].

Depth (`.../image_raw/compressedDepth`, compressed_depth_image_transport): `format`
`"16UC1; compressedDepth png"` or `"... rvl"` (no method: PNG); `data` is a 12-byte
ConfigHeader (int32 format, float32 depthQuantA, float32 depthQuantB; only 32FC1 uses
the quantisation) then a 16-bit PNG or an RVL payload (uint32 cols, uint32 rows, then
Wilson's RVL stream). 16UC1 depth is lossless: the stored millimetres, pixel-exact.

Every payload that does not decode raises BadInputError naming `where` (file, topic,
stamp), as `images` does for raw images.

Writing (`encode_color_jpeg`, `encode_depth_png`, `encode_rgbd`): what image_transport's
publishers write, so that this module's readers, ROS tools and Foxglove read it alike:
colour as `"rgb8; jpeg compressed bgr8"` (the RGB image handed to OpenCV as BGR, so the
JPEG holds true colours), depth as `"16UC1; compressedDepth png"` with the ConfigHeader
(format 0, INV_DEPTH, as compressed_depth_image_transport writes it; quantisation 0, 0:
only 32FC1 uses it).
"""

from __future__ import annotations

import struct

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.recording.images import MILLIMETRE
from hrcdata.recording.integrity import corruption_said, native_stderr

CONFIG_HEADER = struct.Struct("<iff")  # int32 format, float32 depthQuantA, float32 depthQuantB
CONFIG_HEADER_BYTES = CONFIG_HEADER.size
COLOR_CODECS = {"jpeg": ".jpg", "jpg": ".jpg", "png": ".png"}
DEPTH_METHODS = ("png", "rvl")


def _cv2():
    import cv2  # imported on first use: reading raw bags does not need OpenCV

    return cv2


def color_format(fmt: str) -> tuple[str, str]:
    """(codec, channel order of the encoded image) of a CompressedImage `format`."""
    text = (fmt or "").strip().lower()
    rest = text.split(";", 1)[1].strip() if ";" in text else text
    words = rest.split()
    codec = words[0] if words else ""
    order = "bgr8"
    if "compressed" in words and words.index("compressed") + 1 < len(words):
        order = words[words.index("compressed") + 1]
    return codec, order


def depth_format(fmt: str) -> tuple[str, str]:
    """(encoding of the original depth image, method png|rvl) of a compressedDepth `format`."""
    text = (fmt or "").strip()
    encoding, _, rest = text.partition(";") if ";" in text else ("16UC1", "", text)
    words = rest.lower().split()
    method = "png"
    if "compresseddepth" in words and words.index("compresseddepth") + 1 < len(words):
        method = words[words.index("compresseddepth") + 1]
    elif words and words[-1] in DEPTH_METHODS:
        method = words[-1]
    return encoding.strip(), method


def color_transport(fmt: str) -> str:
    codec, _ = color_format(fmt)
    return f"compressed {'jpeg' if codec == 'jpg' else codec}"


def depth_transport(fmt: str) -> str:
    return f"compressedDepth {depth_format(fmt)[1]}"


def _bytes(msg) -> bytes:
    data = msg.data
    return data.tobytes() if isinstance(data, np.ndarray) else bytes(data)


def _imdecode(data: bytes, where: str, what: str) -> np.ndarray:
    cv2 = _cv2()
    # OpenCV logs its own warning for a truncated file; our one line says it instead.
    logging = cv2.utils.logging
    level = logging.getLogLevel()
    logging.setLogLevel(logging.LOG_LEVEL_ERROR)
    try:
        with native_stderr() as said:  # libjpeg and libpng print to fd 2: no line beside ours
            image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED) if data else None
    finally:
        logging.setLogLevel(level)
    if (warning := corruption_said(said)) is not None:
        raise BadInputError(f"{where}: the {what} payload ({len(data)} bytes) does not decode cleanly ({warning}); the image is corrupt")
    if image is None or image.size == 0:
        raise BadInputError(f"{where}: the {what} payload ({len(data)} bytes) does not decode; the image is corrupt or truncated")
    return image


def _check_jpeg_complete(data: bytes, where: str) -> None:
    # libjpeg decodes a truncated stream with a warning, grey-filling what is missing:
    # the stream must start with SOI and end with EOI to be whole.
    body = data.rstrip(b"\x00")
    if not body.startswith(b"\xff\xd8") or not body.endswith(b"\xff\xd9"):
        raise BadInputError(f"{where}: the jpeg payload ({len(data)} bytes) is truncated or is no JPEG (no start/end marker); the image is corrupt")


def decode_compressed_color(msg, where: str) -> np.ndarray:
    """uint8 RGB [H, W, 3] of a sensor_msgs/CompressedImage (JPEG or PNG)."""
    codec, order = color_format(msg.format)
    if codec not in COLOR_CODECS:
        raise BadInputError(f"{where}: compressed colour format {msg.format!r} is not supported (jpeg or png)")
    if order not in ("bgr8", "rgb8", "bgra8", "rgba8", "mono8"):
        raise BadInputError(f"{where}: compressed colour format {msg.format!r}: channel order {order!r} is not supported (8-bit bgr, rgb or mono)")
    data = _bytes(msg)
    if COLOR_CODECS[codec] == ".jpg":
        _check_jpeg_complete(data, where)
    image = _imdecode(data, where, "jpeg" if codec == "jpg" else codec)
    if image.dtype != np.uint8:
        raise BadInputError(f"{where}: compressed colour is {image.dtype} ({msg.format!r}); only 8-bit colour is supported")
    if image.ndim == 2:
        return np.repeat(image[:, :, None], 3, axis=2)
    # OpenCV decodes to BGR order; a file encoded from RGB channels comes back as RGB.
    if order.startswith("rgb"):
        return np.ascontiguousarray(image[:, :, :3])
    # cvtColor: ~0.02 ms against ~0.9 ms for numpy's reversed-channel copy at 640x480.
    cv2 = _cv2()
    return cv2.cvtColor(image, cv2.COLOR_BGRA2RGB if image.shape[2] == 4 else cv2.COLOR_BGR2RGB)


# ----------------------------------------------------------------------------- RVL
def _vle_values(words: np.ndarray) -> np.ndarray:
    """Every variable-length value of an RVL nibble stream, in order (int64).

    Each 32-bit word holds 8 nibbles, most significant first; a nibble is 3 value bits
    (least significant group first) and a continuation bit (0x8)."""
    shifts = np.arange(28, -1, -4, dtype=np.uint32)
    nibbles = ((words[:, None] >> shifts[None, :]) & 0xF).astype(np.int64).ravel()
    ends = (nibbles & 0x8) == 0
    if not ends.any():
        return np.zeros(0, np.int64)
    last_end = int(np.flatnonzero(ends)[-1])
    nibbles, ends = nibbles[: last_end + 1], ends[: last_end + 1]
    value_index = np.concatenate([[0], np.cumsum(ends)[:-1]])  # which value each nibble belongs to
    starts = np.flatnonzero(np.concatenate([[True], ends[:-1]]))
    position = np.arange(len(nibbles)) - starts[value_index]
    if position.max(initial=0) > 10:  # 11 nibbles = 33 bits: no 32-bit value is that long
        raise ValueError("a variable-length value runs past 32 bits")
    return np.bincount(value_index, weights=(nibbles & 0x7) << (3 * position), minlength=len(starts)).astype(np.int64)


def decode_rvl(payload: bytes, num_pixels: int) -> np.ndarray:
    """uint16 [num_pixels] of an RVL stream (Wilson 2017): runs of zeros and of non-zeros,
    each non-zero stored as the zigzag-coded delta from the previous non-zero value."""
    usable = len(payload) - len(payload) % 4
    values = _vle_values(np.frombuffer(payload[:usable], dtype="<u4").astype(np.uint32))
    headers: list[int] = []  # index in `values` of each run's (zeros, nonzeros) pair
    runs: list[int] = []  # zeros, nonzeros, zeros, nonzeros, ...
    i = pixel = 0
    n = len(values)
    listed = values.tolist()
    while pixel < num_pixels:
        if i + 1 >= n:
            raise ValueError(f"the stream ends after {pixel} of {num_pixels} pixels")
        zeros, nonzeros = listed[i], listed[i + 1]
        if zeros + nonzeros == 0 or pixel + zeros + nonzeros > num_pixels or i + 2 + nonzeros > n:
            raise ValueError(f"a run of {zeros} zeros and {nonzeros} values at pixel {pixel} of {num_pixels} does not fit")
        headers += (i, i + 1)
        runs += (zeros, nonzeros)
        pixel += zeros + nonzeros
        i += 2 + nonzeros
    is_delta = np.ones(i, bool)
    is_delta[headers] = False
    positive = values[:i][is_delta]
    deltas = (positive >> 1) ^ -(positive & 1)
    out = np.zeros(num_pixels, np.uint16)
    nonzero = np.repeat(np.tile(np.array([False, True]), len(runs) // 2), runs)
    out[nonzero] = (np.cumsum(deltas) & 0xFFFF).astype(np.uint16)
    return out


def decode_compressed_depth_m(msg, where: str, units_m: float = MILLIMETRE) -> np.ndarray:
    """float32 metres [H, W] of a compressedDepth CompressedImage, NaN where no depth."""
    encoding, method = depth_format(msg.format)
    if encoding.upper() not in ("16UC1", "MONO16"):
        raise BadInputError(f"{where}: compressedDepth of {encoding!r} ({msg.format!r}) is not supported (16UC1 millimetres)")
    if method not in DEPTH_METHODS:
        raise BadInputError(f"{where}: compressedDepth method {method!r} ({msg.format!r}) is not supported (png or rvl)")
    data = _bytes(msg)
    if len(data) <= CONFIG_HEADER_BYTES:
        raise BadInputError(f"{where}: compressedDepth data holds {len(data)} bytes, no more than its {CONFIG_HEADER_BYTES}-byte header; the image is corrupt or truncated")
    payload = data[CONFIG_HEADER_BYTES:]
    if method == "png":
        values = _imdecode(payload, where, "compressedDepth png")
        if values.dtype != np.uint16 or values.ndim != 2:
            raise BadInputError(f"{where}: the compressedDepth png holds {values.dtype} with {1 if values.ndim == 2 else values.shape[2]} channels, not 16-bit grey; the image is corrupt")
    else:
        if len(payload) < 8:
            raise BadInputError(f"{where}: the compressedDepth rvl payload holds {len(payload)} bytes, less than its size header; the image is corrupt or truncated")
        cols, rows = struct.unpack_from("<II", payload)
        if not (0 < cols <= 1 << 15 and 0 < rows <= 1 << 15):
            raise BadInputError(f"{where}: the compressedDepth rvl payload says {cols}x{rows} pixels; the image is corrupt")
        try:
            values = decode_rvl(payload[8:], cols * rows).reshape(rows, cols)
        except ValueError as err:
            raise BadInputError(f"{where}: the compressedDepth rvl payload does not decode ({err}); the image is corrupt or truncated") from None
    depth = values.astype(np.float32)
    if units_m == MILLIMETRE:
        depth /= np.float32(1000.0)  # as images.decode_depth_m: the same floats as a raw 16UC1 image
    else:
        depth *= np.float32(units_m)
    depth[~(depth > 0)] = np.nan
    return depth


# ----------------------------------------------------------------------------- writing
COLOR_JPEG_FORMAT = "rgb8; jpeg compressed bgr8"
DEPTH_PNG_FORMAT = "16UC1; compressedDepth png"
# Chosen by tools/bench_recording.py (BENCHMARKS.md, "Compressed recording"): above 90 the
# colour file grows fast (x1.75 at 95) for little less error; the depth, not the colour,
# makes most of a compressed file.
DEFAULT_JPEG_QUALITY = 90
# zlib level 1, the run-length strategy and PNG's "up" filter on every row: on the
# D435-like depth model's noisy millimetres levels, strategies and filters land between
# 0.53 and 0.59 of the raw bytes (0.69-0.70 unfiltered or with fixed Huffman codes), and
# this one takes 9 ms for 640x480 where libpng's adaptive filter choice takes 18 ms for
# 0.53 and level 9, compressed_depth_image_transport's default, 190 ms for 0.536: the
# encoding shares the machine with the simulation, so time wins over 6 % of the depth
# bytes. The run-length strategy (unlike Huffman-only) shrinks long runs of 0 = no depth.
DEPTH_PNG_LEVEL = 1


def encode_color_jpeg(rgb: np.ndarray, quality: int = DEFAULT_JPEG_QUALITY) -> bytes:
    """The JPEG file of a uint8 RGB [H, W, 3] image, as `COLOR_JPEG_FORMAT` says."""
    cv2 = _cv2()
    bgr = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)
    ok, data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError(f"OpenCV could not encode a {rgb.shape} {rgb.dtype} image as JPEG")
    return data.tobytes()


def decode_color_jpeg(data: bytes, where: str = "jpeg") -> np.ndarray:
    """uint8 RGB [H, W, 3] of a JPEG file that `encode_color_jpeg` wrote (BGR channels)."""
    cv2 = _cv2()
    return cv2.cvtColor(_imdecode(data, where, "jpeg"), cv2.COLOR_BGR2RGB)


def encode_depth_png(depth_mm: np.ndarray) -> bytes:
    """compressedDepth `data` of a uint16 [H, W] millimetre image: the ConfigHeader, then
    a 16-bit grey PNG (lossless), as `DEPTH_PNG_FORMAT` says."""
    cv2 = _cv2()
    params = [cv2.IMWRITE_PNG_COMPRESSION, DEPTH_PNG_LEVEL, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE]
    if hasattr(cv2, "IMWRITE_PNG_FILTER"):  # OpenCV >= 4.11; before, libpng picks a filter per row
        params += [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP]
    ok, png = cv2.imencode(".png", np.ascontiguousarray(depth_mm, dtype=np.uint16), params)
    if not ok:
        raise ValueError(f"OpenCV could not encode a {depth_mm.shape} depth image as PNG")
    return CONFIG_HEADER.pack(0, 0.0, 0.0) + png.tobytes()


def encode_rgbd(images: list[tuple[np.ndarray, np.ndarray]], quality: int = DEFAULT_JPEG_QUALITY) -> list[tuple[bytes, bytes]]:
    """(JPEG colour, compressedDepth PNG) of each (RGB, depth millimetres) pair, in order:
    one tick's cameras, the unit of work the writer hands its encoding process."""
    return [(encode_color_jpeg(rgb, quality), encode_depth_png(mm)) for rgb, mm in images]


def serve_encoding() -> None:
    """The writer's encoding process (`hrcdata.recording.writer`): reads pickled
    (images, quality) requests on stdin, answers each with ("ok", encode_rgbd(...)) or
    ("error", one line) on stdout, in order; ends when stdin closes."""
    import os
    import pickle
    import signal
    import sys

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the writer's to handle
    requests = sys.stdin.buffer
    answers = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # a stray print goes to stderr, not into the answers
    while True:
        try:
            images, quality = pickle.load(requests)
        except EOFError:
            return
        try:
            answer = ("ok", encode_rgbd(images, quality))
        except Exception as err:  # the writer raises it as the tick's error
            answer = ("error", f"{type(err).__name__}: {err}")
        pickle.dump(answer, answers, protocol=pickle.HIGHEST_PROTOCOL)
        answers.flush()
