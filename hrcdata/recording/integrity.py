"""Never accept corrupt data: message schemas checked against the standard types, and
one decoder per schema that turns every decoding failure into one line.

The containers check their own structure and CRCs (`mcap_file`, `sources`); this
module checks what they cannot: that a schema which claims to be a standard ROS type
(sensor_msgs/msg/Image, ...) has exactly that type's fields, in order, with their
types. A one-byte flip in a schema text that still parses (a renamed field, a changed
array length) would otherwise decode every message into wrong values, or into objects
that lack the fields the reader needs. The references are the standard definitions
shipped with the `rosbags` library (ROS 2 Jazzy for CDR, ROS 1 Noetic for ROS 1
bags; the types hrcdata reads are the same in every distribution), plus the
librealsense SDK's own StreamInfo.
"""

from __future__ import annotations

import contextlib
import functools
import io
import os
import sys
import tempfile
import threading
from contextlib import redirect_stderr
from dataclasses import dataclass
from typing import Any, Callable

from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from hrcdata.errors import BadInputError

# What to tell the user whose file is corrupt.
RECOVER_HINT = "re-record it, or read what is intact with `hrcdata record info --recover`"
# ... and of an image that does not decode in an intact file (every reading verb has the flag).
FRAME_HINT = "--recover (record info, perceive, extract, inspect) drops that frame and reads on"
# A corrupt length prefix must not make the decoder loop over billions of elements.
_MAX_SEQUENCE_LENGTH = 2**28
_IDL_SEPARATOR = "=" * 80 + "\n"

# Types rosbags' ROS 1 store lacks: tf2_msgs/TFMessage (ROS Noetic's /tf) and
# librealsense's realsense_msgs/StreamInfo (its SDK .bag files).
_EXTRA_ROS1_DEFINITIONS = {
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "realsense_msgs/msg/StreamInfo": "uint32 fps\nstring encoding\nbool is_recommended\n",
}


def one_line(err: BaseException) -> str:
    """`Type: message` of an exception, whitespace collapsed (for a one-line error)."""
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def corrupt(where: str, what: str, err: BaseException | None = None) -> BadInputError:
    """The one-line error of corrupt data `where` (a path, a topic...)."""
    detail = f" ({one_line(err)})" if err is not None else ""
    return BadInputError(f"{where}: {what}{detail}; the data is corrupt; {RECOVER_HINT}")


@functools.lru_cache(maxsize=None)
def _reference(ros1: bool):
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_JAZZY)
    if ros1:
        for name, text in _EXTRA_ROS1_DEFINITIONS.items():
            store.register(get_types_from_msg(text, name))
    return store


def reference_definition(type_name: str, ros1: bool) -> str | None:
    """The standard .msg text of `type_name` with its dependencies (None if not standard)."""
    store = _reference(ros1)
    if type_name not in store.fielddefs:
        return None
    return store.generate_msgdef(type_name, ros_version=1 if ros1 else 2)[0]


def _fields(fielddef) -> list:
    """Field list (name, type) of a rosbags field definition, constants left out."""
    return list(fielddef[1])


def _type_text(node) -> str:
    """A rosbags field type as .msg text: uint32, float64[9], uint8[], pkg/msg/Type."""
    nodetype, detail = node
    kind = getattr(nodetype, "name", str(nodetype))
    if kind == "BASE":
        return str(detail[0])
    if kind == "NAME":
        return str(detail)
    inner, size = detail
    return f"{_type_text(inner)}[{size if kind == 'ARRAY' else ''}]"


def _describe_field(field) -> str:
    name, node = field
    return f"'{_type_text(node)} {name}'"


def check_against_standard(types: dict, root: str, ros1: bool) -> str | None:
    """Why the definitions `types` of `root` (and of every type it uses) differ from the
    standard ones, or None when they match. Types without a standard definition (a
    driver's own messages) are not checked."""
    reference = _reference(ros1).fielddefs
    seen: set[str] = set()
    pending = [root]
    while pending:
        name = pending.pop()
        if name in seen:
            continue
        seen.add(name)
        if name not in types:
            return f"it uses {name} but does not define it"
        got = _fields(types[name])
        for _, (nodetype, detail) in got:
            # Nested message types: a NAME node or a sequence/array of one.
            inner = detail[0] if isinstance(detail, tuple) and detail and isinstance(detail[0], tuple) else None
            if isinstance(detail, str):
                pending.append(detail)
            elif inner is not None and isinstance(inner[1], str):
                pending.append(inner[1])
        if name not in reference:
            continue
        want = _fields(reference[name])
        if got != want:
            for index in range(max(len(got), len(want))):
                g = got[index] if index < len(got) else None
                w = want[index] if index < len(want) else None
                if g != w:
                    got_text = _describe_field(g) if g else "nothing"
                    want_text = _describe_field(w) if w else "nothing"
                    return f"{name} field {index + 1} is {got_text}, the standard type has {want_text}"
    return None


def _parse_definition(type_name: str, text: str, encoding: str) -> dict:
    # The vendored rosidl parsers of other libraries print to stderr; rosbags' do not,
    # but keep stderr to the one error line whatever a parser does.
    with redirect_stderr(io.StringIO()):
        if encoding == "ros2idl" or text.startswith(_IDL_SEPARATOR + "IDL: "):
            types: dict = {}
            parts = text.split(_IDL_SEPARATOR)[1:] if text.startswith(_IDL_SEPARATOR) else [text]
            for part in parts:
                body = part.split("\n", 1)[1] if part.startswith("IDL: ") else part
                types.update(get_types_from_idl(body))
            return types
        return get_types_from_msg(text, type_name)


@dataclass(frozen=True)
class MessageDecoder:
    """Decodes the messages of one schema into rosbags message objects, or raises."""

    type_name: str
    decode: Callable[[Any], Any]


def make_decoder(type_name: str, definition: str, encoding: str, *, ros1: bool, where: str) -> MessageDecoder:
    """A decoder for `type_name` messages from the file's own `definition` (the schema
    text: `ros2msg`, `ros2idl` or a ROS 1 message definition), checked against the
    standard definition. An empty definition (old rosbag2 sqlite files store none)
    falls back to the standard one. Raises BadInputError naming `where`."""
    decoder = _decoder(type_name, definition, encoding, ros1)
    if isinstance(decoder, str):
        if decoder.startswith("!"):  # not corruption: a type hrcdata cannot know
            raise BadInputError(f"{where}: {decoder[1:]}")
        raise corrupt(where, decoder)
    return decoder


# The same schemas recur in every file of a batch and every split file of a bag.
@functools.lru_cache(maxsize=256)
def _decoder(type_name: str, definition: str, encoding: str, ros1: bool) -> MessageDecoder | str:
    """The decoder, or why there is none (a '!' first: not the file's fault)."""
    if not definition.strip():
        definition = reference_definition(type_name, ros1) or ""
        if not definition:
            return f"!the file has no definition of {type_name} and it is not a standard ROS type"
        encoding = "ros1msg" if ros1 else "ros2msg"
    try:
        types = _parse_definition(type_name, definition, encoding)
    except Exception as err:  # any parser error: the schema text is not a valid definition
        return f"its schema {type_name!r} does not parse ({one_line(err)})"
    # builtin_interfaces/Time and Duration are implicit (ROS 1's `time`, `duration`).
    store = get_typestore(Stores.EMPTY)
    store.max_sequence_length = _MAX_SEQUENCE_LENGTH
    problem = check_against_standard({**store.fielddefs, **types}, type_name, ros1)
    if problem is not None:
        return f"its schema {type_name!r} is not the standard one: {problem}"
    try:
        store.register(types)
    except Exception as err:
        return f"its schema {type_name!r} cannot be used ({one_line(err)})"
    deserialize = store.deserialize_ros1 if ros1 else store.deserialize_cdr

    def decode(data):
        return deserialize(data, type_name)

    return MessageDecoder(type_name, decode)


def cached_decoder(type_name: str, definition: str, encoding: str, ros1: bool, where: str) -> MessageDecoder:
    return make_decoder(type_name, definition, encoding, ros1=ros1, where=where)


class FrameDrops:
    """What `--recover` does with a frame whose image does not decode (a corrupt JPEG,
    PNG, compressedDepth or video packet in an intact container): without `recover`
    the one-line error stands; with it the synchronised frame is dropped and the error
    kept in `lines`, which `Recording.dropped` lists beside what the container lost.
    Only corruption is dropped (an error that says the data is corrupt): a format
    hrcdata does not read, or depth it cannot register, fails every frame alike and
    stays the recording's error."""

    def __init__(self, recover: bool):
        self.recover = recover
        self.lines: list[str] = []

    def attempt(self, stamp_ns: int, make: Callable[[], Any]) -> Any:
        """`make()`, or None for a frame dropped in recover mode."""
        try:
            return make()
        except BadInputError as err:
            corrupt_data = "is corrupt" in str(err).rsplit(": ", 1)[-1]  # the verdict, not a path that says "corrupt"
            if not (self.recover and corrupt_data):
                if corrupt_data and "--recover" not in str(err):
                    raise BadInputError(f"{err}; {FRAME_HINT}") from None
                raise
            self.drop(stamp_ns, err)
            return None

    def drop(self, stamp_ns: int, err: BadInputError) -> None:
        self.lines.append(f"dropped the frame at {stamp_ns} ns: {err}")


# What the C image libraries print to the process's stderr (fd 2) while they decode:
# libjpeg's warnings ("Corrupt JPEG data: ...", "Premature end of JPEG file": it decodes on,
# filling in what it could not read), libpng's errors, OpenCV's own log. Said instead by
# the one line of the error; a warning that says the data is corrupt is that error.
CORRUPTION_WARNINGS = ("Corrupt JPEG data", "Premature end of JPEG file", "libpng error", "libpng warning")
_native = threading.local()
_native_lock = threading.Lock()


@contextlib.contextmanager
def native_stderr():
    """Collect what C code writes to fd 2 while the block runs (a list of lines, filled
    on exit) instead of letting it reach the terminal. One fd is swapped process-wide,
    so blocks take a lock; the capture file is kept and reused (a few syscalls a call)."""
    said: list[str] = []
    with _native_lock:
        if getattr(_native, "file", None) is None:
            _native.file = tempfile.TemporaryFile()
        capture = _native.file.fileno()
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(capture, 2)
        try:
            yield said
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            size = os.lseek(capture, 0, os.SEEK_END)
            if size:
                os.lseek(capture, 0, os.SEEK_SET)
                said += os.read(capture, min(size, 1 << 16)).decode(errors="replace").splitlines()
                os.ftruncate(capture, 0)
            os.lseek(capture, 0, os.SEEK_SET)


def corruption_said(lines: list[str]) -> str | None:
    """The first line a decoder wrote that says its data is corrupt (None: none did)."""
    return next((line.strip() for line in lines if line.strip().startswith(CORRUPTION_WARNINGS)), None)
