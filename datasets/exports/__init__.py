"""Exports: a trajectory dataset in the formats other learners read, each written by
its own library (DESIGN.md, "Exports"), none imported unless its format is asked for.

==========  ===============================  =========================================
format      library (extra)                  what ``out`` holds
==========  ===============================  =========================================
minari      Minari 0.5 (``hrcdata[export]``)  a Minari datasets root: one dataset per
                                             agent, or the joint team (``to_minari``)
imitation   imitation 1.0.1, in its own      one folder per agent of
            environment (``setup.sh          ``TrajectoryWithRew`` (``to_imitation``)
            --extras imitation``)
hf          Hugging Face ``datasets``         a ``save_to_disk`` folder, typed features
            (``hrcdata[export]``)             (``to_hf``)
==========  ===============================  =========================================

The rules every format follows (the not-seen value, rewards, episode ends, metadata)
are in ``episodes``. This package depends on the dataset format alone: the caller
passes the true rewards (``episodes.Rewards``) and, for a team of per-agent steps, the
join in time.

LeRobot is not among them: lerobot >= 0.5 needs Python >= 3.12, 0.4.4 installs beside
hrcdata's torch only without its dependencies and reads videos through torchvision,
which does not run beside the CPU torch; its format is not written by hand here.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

from hrcdata.datasets.exports.episodes import STATE_ENCODINGS, TEAM, JoinByStamp, Rewards, agents_to_export
from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.errors import BadInputError
from hrcdata.fileio import write_dir_atomically

FORMATS = ("minari", "imitation", "hf")
# Modules a format needs in hrcdata's own environment (imitation's live in its own).
_NEEDS = {"minari": ("minari", "h5py", "gymnasium")}
EXTRA_HINT = "pip install 'hrcdata[export]' (or bash tools/setup.sh --extras export)"

__all__ = ["FORMATS", "STATE_ENCODINGS", "TEAM", "Exported", "Rewards", "check_format", "export_dataset"]


@dataclass(frozen=True)
class Exported:
    """What an export wrote: the format, the folder, and per dataset in it its id (a
    Minari dataset id, an agent's folder, the agents of an hf table) and counts."""

    fmt: str
    out: Path
    datasets: tuple[dict, ...]


def check_format(fmt: str) -> None:
    """A known format whose libraries are installed, or one line saying what to do."""
    if fmt not in FORMATS:
        raise BadInputError(f"--format {fmt!r} is not one of {', '.join(FORMATS)}")
    if fmt == "hf":
        from hrcdata.datasets.exports.to_hf import hf_datasets
        hf_datasets()  # the library past this repository's datasets/ folder, or the hint
        return
    if fmt == "imitation":
        from hrcdata.datasets.exports.to_imitation import imitation_python
        imitation_python()  # its own environment, or how to make it
        return
    missing = [m for m in _NEEDS[fmt] if importlib.util.find_spec(m) is None]
    if missing:
        raise BadInputError(f"--format {fmt} needs the optional extra `export` ({', '.join(missing)} not "
                            f"installed): {EXTRA_HINT}")


def export_dataset(ds: TrajectoryDataset, fmt: str, out: str | Path, *, agent: str | None = None,
                   rewards: Rewards | None = None, state: str = "factors", source: str = "",
                   join_by_stamp: JoinByStamp | None = None) -> Exported:
    """Write ``ds`` as ``fmt`` into the folder ``out``, atomically (a temporary sibling
    renamed into place). ``agent``: one agent, ``TEAM`` (minari: the joint team) or None
    (each agent); ``state``: ``factors`` (MultiDiscrete) or ``index`` (Discrete of the
    flat state) for minari and imitation; ``rewards``: the true rewards (None: zeros,
    said in the metadata)."""
    check_format(fmt)
    if state not in STATE_ENCODINGS:
        raise BadInputError(f"--state {state!r} is not one of {', '.join(STATE_ENCODINGS)}")
    agents_to_export(ds, agent)
    if agent == TEAM and fmt == "hf":
        agent = None  # the table holds every agent's rows: the team is the whole table
    rewards = rewards or Rewards(None, "none: no true reward was given; every reward is 0")
    written: list[dict] = []

    def write_into(tmp: Path) -> None:
        if fmt == "minari":
            from hrcdata.datasets.exports.to_minari import write_minari
            written.extend(write_minari(ds, tmp, agent=agent, rewards=rewards, encoding=state, source=source,
                                        join_by_stamp=join_by_stamp))
        elif fmt == "imitation":
            from hrcdata.datasets.exports.to_imitation import write_imitation
            written.extend(write_imitation(ds, tmp, agent=agent, rewards=rewards, encoding=state, source=source))
        else:
            from hrcdata.datasets.exports.to_hf import write_hf
            written.extend(write_hf(ds, tmp, agent=agent, rewards=rewards, source=source))

    path = write_dir_atomically(Path(out), write_into)
    return Exported(fmt, path, tuple(written))
