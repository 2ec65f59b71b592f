"""The one `--out` rule every verb follows, checked before any work starts.

- An output that exists is refused unless the user passes `--overwrite` (an empty
  folder holds nothing to lose and is taken as it is). Verbs that can continue take
  `--append` (`record`: more episodes, listed in the folder's manifest) or `--resume`.
- An output that is, contains or lies inside one of the verb's inputs is always
  refused, `--overwrite` or not.
- A folder output never replaces a file, and a file output never replaces a folder.
- The place must be writable: the nearest existing folder on the way to it must be a
  writable folder (checked without creating anything).
- A lock (`.<name>.lock` beside the output, `flock`ed) stops two runs writing one
  output; it is released when the process ends, however it ends.

    with claim_output(args.out, inputs=[dataset], overwrite=args.overwrite) as out:
        write_dir_atomically(out, ...)

Folders come out with the user's umask (`hrcdata.fileio` chmods its temporary
folders), not 0700.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path
from typing import Iterable, Iterator

from hrcdata.errors import BadInputError

KINDS = ("dir", "file", "files")


def _resolve(path: str | os.PathLike) -> Path:
    return Path(os.path.abspath(os.path.expanduser(os.fspath(path))))


def _inside(child: Path, parent: Path) -> bool:
    return child == parent or parent in child.parents


def check_not_an_input(out: Path, inputs: Iterable[str | os.PathLike], flag: str = "--out") -> None:
    """Refuse an output that is, contains or lies inside an input."""
    real_out = Path(os.path.realpath(out))
    for given in inputs:
        source = _resolve(given)
        real_in = Path(os.path.realpath(source))
        if _inside(real_out, real_in):
            what = "is" if real_out == real_in else "lies inside"
            raise BadInputError(f"{flag} {out} {what} the input {given}; write the output somewhere else")
        if _inside(real_in, real_out):
            raise BadInputError(f"{flag} {out} contains the input {given}; replacing it would destroy the input; "
                                f"write the output somewhere else")


def check_writable(out: Path, flag: str = "--out") -> None:
    """The nearest existing folder on the way to `out` is a folder this process may write."""
    probe = out.parent
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise BadInputError(f"{flag} {out}: cannot write there ({probe} is a file, not a folder); choose another path")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise BadInputError(f"{flag} {out}: cannot write there ({probe}: permission denied); choose a writable path")


def check_output(out: str | os.PathLike, *, kind: str = "dir", inputs: Iterable = (), overwrite: bool = False,
                 append: bool = False, names: Iterable[str] = (), flag: str = "--out",
                 can_append: bool = False) -> Path:
    """Check the rule for an output about to be written; returns its absolute path.

    kind: "dir" (a folder written as a whole), "file", or "files" (the files `names`
    inside the folder `out`, which may hold other things: experiment results)."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}")
    path = _resolve(out)
    check_not_an_input(path, inputs, flag)
    if kind == "files":
        if path.exists() and not path.is_dir():
            raise BadInputError(f"{flag} {out} is a file; results go into a folder: choose another path")
        clash = [n for n in names if (path / n).exists()]
        if clash and not overwrite:
            raise BadInputError(f"{flag} {out} already holds {clash[0]}"
                                f"{f' and {len(clash) - 1} more result files' if len(clash) > 1 else ''} of this run; "
                                f"pass --overwrite to replace them, or choose another folder")
    elif path.exists() or path.is_symlink():
        if kind == "dir" and not path.is_dir():
            raise BadInputError(f"{flag} {out} is a file, not a folder; choose a new folder path (nothing was written)")
        if kind == "file" and path.is_dir():
            raise BadInputError(f"{flag} {out} is a folder, not a file; choose a file path")
        empty_dir = path.is_dir() and not any(path.iterdir())
        if not (empty_dir or overwrite or (append and can_append)):
            hint = "--overwrite to replace it" + (" or --append to add to it" if can_append else "")
            raise BadInputError(f"{flag} {out} already exists; pass {hint}, or choose another path")
    check_writable(path, flag)
    return path


@contextlib.contextmanager
def output_lock(out: Path, flag: str = "--out") -> Iterator[None]:
    """Hold `.<name>.lock` beside `out` for the block; refuse if another run holds it."""
    out = _resolve(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    lock_path = out.parent / f".{out.name}.lock"
    fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            raise BadInputError(f"{flag} {out} is being written by another hrcdata run (pid {holder}); wait for it "
                                f"to finish or choose another path") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        try:
            yield
        finally:
            with contextlib.suppress(OSError):
                os.unlink(lock_path)
    finally:
        os.close(fd)


@contextlib.contextmanager
def claim_output(out: str | os.PathLike, **rule) -> Iterator[Path]:
    """`check_output(out, **rule)`, then hold the output's lock for the block."""
    path = check_output(out, **rule)
    with output_lock(path, rule.get("flag", "--out")):
        # Checked again under the lock: another run may have written it meanwhile.
        check_output(out, **rule)
        yield path
