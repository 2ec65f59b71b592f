"""Atomic outputs: write under a temporary sibling name, rename into place on success.

A crash or an error mid-write never leaves a file or folder at the real path that looks
whole; an older output at that path stays intact until the new one is complete.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Callable, Iterator, IO


def current_umask() -> int:
    """The process umask (read from /proc where it can be, since setting it to read it
    back is not thread-safe)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    umask = os.umask(0o022)
    os.umask(umask)
    return umask


def open_partial(path: str | os.PathLike, mode: str = "wb", **open_kwargs) -> tuple[IO, Path]:
    """A new temporary sibling of ``path`` (``.<name>.<random>.partial``) open for
    writing, and its path: the first half of an atomic write, for streaming writers."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    return os.fdopen(fd, mode, **open_kwargs), Path(tmp)


def commit_partial(file: IO, tmp: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Make the partial file durable (flush, fsync), close it and rename it to ``path``."""
    file.flush()
    os.fsync(file.fileno())
    file.close()
    # mkstemp creates 0600; give the file the permissions a plain open() would.
    os.chmod(tmp, 0o666 & ~current_umask())
    os.replace(tmp, path)
    return Path(path)


@contextlib.contextmanager
def atomic_output_file(path: str | os.PathLike, mode: str = "w", **open_kwargs) -> Iterator[IO]:
    """``with atomic_output_file(p, "wb") as f: ...`` writes ``p`` atomically."""
    f, tmp = open_partial(path, mode, **open_kwargs)
    try:
        with f:
            yield f
            commit_partial(f, tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomically(path: str | os.PathLike, text: str) -> Path:
    with atomic_output_file(path, "w") as f:
        f.write(text)
    return Path(path)


def write_csv_rows(path: str | os.PathLike, rows, columns, float_digits: int = 10) -> Path:
    """A CSV of `rows` (dicts; keys outside `columns` left out, missing ones empty) with
    the header `columns`, floats at `float_digits` significant digits, written atomically."""
    import csv

    with atomic_output_file(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(columns), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.{float_digits}g}" if isinstance(v, float) else v) for k, v in r.items()})
    return Path(path)


def write_dir_atomically(target: str | os.PathLike, write_into: Callable[[Path], None]) -> Path:
    """Call ``write_into(tmp_dir)`` and rename the folder to ``target`` on success.

    An existing ``target`` is moved aside first and removed only once the new folder
    is in place, so a failure keeps one whole copy."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=target.parent))
    try:
        # mkdtemp creates 0700; give the folder the permissions a plain mkdir would.
        os.chmod(tmp, 0o777 & ~current_umask())
        write_into(tmp)
        if target.exists():
            old = target.with_name(f".{target.name}.old-{os.getpid()}")
            os.replace(target, old)
            os.replace(tmp, target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return target


def read_json_document(path: str | os.PathLike, fmt: str, what: str) -> dict:
    """A JSON object whose "format" is `fmt` (dataset.json, model.json, ...), or one
    line of BadInputError naming the file and what is wrong with it."""
    import json

    from hrcdata.errors import BadInputError

    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise BadInputError(f"{path}: not a readable {what} ({err})") from None
    if not isinstance(doc, dict) or doc.get("format") != fmt:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise BadInputError(f"{path}: format {found!r} is not {fmt!r}; is this an hrcdata {what}?")
    return doc


def read_yaml_document(path: str | os.PathLike, missing: str, unreadable: str):
    """The YAML (or JSON) document in `path` (data only: `yaml.safe_load`), or one line of
    BadInputError: "PATH: `missing`" where there is no such file, "PATH: `unreadable`
    (the parser's reason)" where it does not read."""
    import yaml

    from hrcdata.errors import BadInputError

    try:
        return yaml.safe_load(Path(path).read_text())
    except FileNotFoundError:
        raise BadInputError(f"{path}: {missing}") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise BadInputError(f"{path}: {unreadable} ({' '.join(str(err).split())[:120]})") from None


def write_weights_document(path: str | os.PathLike, doc: dict) -> None:
    """A network's weights and configs (`doc`, with its "format"), written atomically;
    `read_weights_document` reads it back."""
    import torch

    with atomic_output_file(path, "wb") as f:
        torch.save(doc, f)


def read_weights_document(path: str | os.PathLike, fmt: str, what: str, train_hint: str) -> dict:
    """A torch-saved dict whose "format" is `fmt` (a network's weights with their
    configs), or one line of BadInputError. Weights are data, never code:
    torch.load with weights_only=True. `train_hint` names the command that makes one."""
    import torch

    from hrcdata.errors import BadInputError

    try:
        doc = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise BadInputError(f"{path}: no such {what} file; train one with `{train_hint}`") from None
    except Exception as err:
        raise BadInputError(f"{path}: not readable {what} ({type(err).__name__}: "
                            f"{' '.join(str(err).split())[:160]})") from None
    if not isinstance(doc, dict) or doc.get("format") != fmt:
        raise BadInputError(f"{path}: not {what} (format {fmt!r})")
    return doc
