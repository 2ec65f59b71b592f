"""`manifest.json` of a recordings folder: which run wrote which file.

    {"format": "hrcdata.recordings/1",
     "runs": [{"run": 1, "started_utc": "...", "finished_utc": "...", "complete": true,
               "cell": "sorting", "config": {...}, "seed": 0, "episodes": 4, "seconds": 10.0,
               "compression": "lz4", "start_ns": ..., "hrcdata_version": "...",
               "files": [{"name": "sorting_0_000.mcap", "episode": 0, "seed": 123, "ticks": 100,
                          "bytes": 1234, "sha256": "..."}]}]}

`hrcdata record --append` adds a run; a run cut short by an interrupt is kept with
`"complete": false` and the files it finished. The manifest is rewritten atomically.
"""

from __future__ import annotations

import json
from pathlib import Path

from hrcdata.errors import BadInputError
from hrcdata.fileio import write_text_atomically

MANIFEST = "manifest.json"
FORMAT = "hrcdata.recordings/1"


def read_manifest(folder: Path) -> dict:
    """The folder's manifest, or an empty one (a folder written before manifests)."""
    path = Path(folder) / MANIFEST
    if not path.exists():
        return {"format": FORMAT, "runs": []}
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise BadInputError(f"{path}: unreadable manifest ({err}); move it aside to record here") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or not isinstance(doc.get("runs"), list):
        raise BadInputError(f"{path}: not an hrcdata recordings manifest (format {FORMAT!r})")
    return doc


def write_manifest(folder: Path, doc: dict) -> Path:
    return write_text_atomically(Path(folder) / MANIFEST, json.dumps(doc, indent=2) + "\n")


def owner_of(doc: dict, name: str) -> int | None:
    """The run that wrote file `name`, if the manifest lists it."""
    for run in doc["runs"]:
        if any(f["name"] == name for f in run.get("files", ())):
            return run["run"]
    return None
