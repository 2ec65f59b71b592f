"""Where an inspection goes: an .rrd file, written atomically, and/or a live viewer.

rerun's FileSink streams chunks to its path from a background thread and writes the
file's footer (the manifest of every chunk) only when the sink is dropped, which
`disconnect()` does after flushing. So the file is complete once `disconnect()` has
returned; it is then checked (a readable footer), made durable and renamed into place.
Until then it lives under a temporary name beside the target, removed on any failure.

An .rrd opens only in viewers of adjacent minor versions of the SDK that wrote it
(`RRD_VIEWERS`).
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import uuid
import warnings
from pathlib import Path
from typing import Callable

import rerun as rr

from hrcdata.errors import BadInputError, HrcdataError
from hrcdata.fileio import commit_partial
from hrcdata.datasets.inspection.session import Inspection, InspectionSummary

APPLICATION_ID = "hrcdata_inspect"
_MAJOR_MINOR = ".".join(rr.__version__.split(".")[:2])
_NEXT_MINOR = f"{_MAJOR_MINOR.split('.')[0]}.{int(_MAJOR_MINOR.split('.')[1]) + 1}"
RRD_VIEWERS = f"rerun {_MAJOR_MINOR} or {_NEXT_MINOR} (pip install 'rerun-sdk=={_MAJOR_MINOR}.*' gives one)"


def new_stream() -> rr.RecordingStream:
    return rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))


def check_display() -> None:
    """--spawn starts the native viewer, which needs a display (Linux: X11 or Wayland)."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise BadInputError("--spawn starts the rerun viewer, which needs a display (DISPLAY and WAYLAND_DISPLAY are "
                            "unset); write a file with --save FILE.rrd and open it where you have one")


def viewer_executable() -> str | None:
    """The viewer installed with this SDK (`rerun` beside the interpreter, as in a
    virtual environment run without activating it), else None: rerun looks on PATH."""
    beside = Path(sys.executable).parent / ("rerun.exe" if sys.platform == "win32" else "rerun")
    return str(beside) if beside.is_file() and shutil.which("rerun") is None else None


def check_complete_rrd(path: Path) -> None:
    """The file has rerun's footer: the writer finished it (a truncated or cut-off
    file has none; rerun then warns that it is 'legacy')."""
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            RrdReader(path).store()
        except Exception as err:  # rerun raises ValueError, OSError or its warning
            raise HrcdataError(f"{path}: rerun did not finish the file ({type(err).__name__}: {err}); is the disk full?") from None


def log_inspection(inspection: Inspection, *, save: Path | None = None, spawn: bool = False,
                   on_frame: Callable[[int], None] | None = None) -> InspectionSummary:
    """Log `inspection` to `save` (an .rrd, atomically) and/or a spawned viewer."""
    if save is None and not spawn:
        raise ValueError("log_inspection needs save or spawn")
    stream = new_stream()
    partial = None
    sinks = []
    if save is not None:
        save.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{save.name}.", suffix=".partial", dir=save.parent)
        os.close(fd)
        partial = Path(name)
        sinks.append(rr.FileSink(partial))
    if spawn:
        rr.spawn(connect=False, executable_path=viewer_executable(), recording=stream)
        sinks.append(rr.GrpcSink())
    # rerun's default turns a rejected log call into a warning and goes on, which
    # would leave a file that looks whole without what was rejected: here it raises.
    strict = rr.strict_mode()
    rr.set_strict_mode(True)
    try:
        stream.set_sinks(*sinks, default_blueprint=inspection.blueprint())
        summary = inspection.log(stream, on_frame)
        stream.flush()
        stream.disconnect()
        if partial is not None:
            check_complete_rrd(partial)
            with open(partial, "rb+") as f:
                commit_partial(f, partial, save)
        return summary
    except BaseException:
        stream.disconnect()
        if partial is not None:
            partial.unlink(missing_ok=True)
        raise
    finally:
        rr.set_strict_mode(strict)
