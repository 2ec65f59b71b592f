"""Closed loop in the assembly cell (issue 31 s. 3; thesis 7.3.2's physical study): a
learned robot policy of the ``assembly-open`` domain drives the Panda beside the task's
scripted human, against the Dec-AIRL policy (the human always present) and the scripted
expert on the same seeds.

Policies: an open-team model folder (``team_model.write_open_team_model``: ``hrcdata
train odec-airl``, or the closed baseline ``assembly_open_experiments.
ClosedAssemblyDecAIRL``) acts by its actors' first most probable action in every (team
id, local state), computed here from its checkpoint (``odec_airl.model_policy_tables``;
the CSV holds only the pairs the demonstrations visit, the actors give every state). A
model whose written rows all have the human present (team id 3) is a closed-team model:
its episodes run the closed team (the human called in before the first step, never
leaving). The scripted expert runs the open team (the task's own expert).

The episodes themselves run in the cell (``hrcdata.sim.cells.assembly.closed_loop.
run_episode``, given to `evaluate` by the CLI: irl does not import the simulator); its
docstring defines the counts. Per policy, `summarise` totals them over the seeds (only
assembled episodes count towards the steps and seconds to assemble; ``finished`` says how
many). ``human_time_saved``: 1 − (the open model's human seconds) / (the closed model's),
summed over the seeds both assembled (the thesis's physical study: 18.39 % less of the
human's time with oDec-AIRL's policy than with Dec-AIRL's).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Callable

import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.fileio import read_json_document
from hrcdata.irl.team_model import MODEL_FILE, MODEL_FORMAT, OpenTeamPolicy
from hrcdata.tasks import assembly as A

DOMAIN = "assembly-open"
EXPERT = "expert"
COUNTS = ("steps", "seconds", "human_steps", "human_seconds", "refused_actions", "same_part", "adverse", "calls")


def model_domain(model_dir: str | Path) -> str | None:
    """The ``domain`` of MODEL_DIR/model.json (None if it has none); one line if unreadable."""
    doc = read_json_document(Path(model_dir) / MODEL_FILE, MODEL_FORMAT, "team model")
    return doc.get("domain")


@dataclasses.dataclass(frozen=True)
class AssemblyModel:
    """A learned assembly-open robot policy: ``table`` [4, 231] greedy action indices by
    (team id, local state) (-1 where the team cannot occur), whether it is a closed-team
    model, its learner's name and folder."""

    table: np.ndarray
    closed: bool
    learner: str
    model_dir: str

    @classmethod
    def load(cls, model_dir: str | Path) -> "AssemblyModel":
        from hrcdata.irl.odec_airl import model_policy_tables

        model_dir = Path(model_dir)
        doc = read_json_document(model_dir / MODEL_FILE, MODEL_FORMAT, "team model")
        if doc.get("domain") != DOMAIN:
            raise BadInputError(f"{model_dir / MODEL_FILE}: a model of domain {doc.get('domain')!r}; the assembly "
                                f"closed loop needs one of {DOMAIN} (hrcdata train odec-airl on an "
                                f"`hrcdata expert assembly-open` dataset)")
        policy = OpenTeamPolicy.load(model_dir)  # the written rows: checked, and they say open or closed
        if tuple(policy.agents) != tuple(A.AGENTS) or tuple(policy.action_names) != tuple(A.ACTIONS):
            raise BadInputError(f"{model_dir / MODEL_FILE}: agents {list(policy.agents)} and actions "
                                f"{list(policy.action_names)}, expected {list(A.AGENTS)} and {list(A.ACTIONS)}")
        teams = {team for team, _ in policy.rows[A.AGENTS[A.ROBOT]]}
        if not teams:
            raise BadInputError(f"{model_dir / 'policy_robot.csv'}: no rows; the robot's policy is missing")
        probs = model_policy_tables(model_dir, doc)[A.ROBOT]  # [4, 231, 8]
        table = np.full(probs.shape[:2], -1, dtype=np.int64)
        for team in A.TEAMS:
            table[team] = np.argmax(probs[team], axis=1)
        return cls(table, teams == {A.team_id(True)}, str(doc.get("learner", "")), str(model_dir))


@dataclasses.dataclass(frozen=True)
class AssemblyClosedLoopSettings:
    episodes: int
    seed: int = 0
    order: str = "random"           # random (drawn from each seed) | task1 | task2
    width: int = 16                 # nothing reads the images: the smallest render
    height: int = 12
    robot_step_s: float = 2.5
    human_step_s: float = 2.0
    max_steps: int = A.MAX_STEPS

    def __post_init__(self):
        if self.episodes < 1:
            raise BadInputError(f"--episodes must be positive, got {self.episodes}")
        if self.seed < 0:
            raise BadInputError(f"--seed must be non-negative, got {self.seed}")
        if self.order not in ("random", *A.STUDY_ORDERS):
            raise BadInputError(f"--order must be random or one of {', '.join(A.STUDY_ORDERS)}, got {self.order!r}")
        if self.max_steps < 1:
            raise BadInputError(f"max_steps must be positive, got {self.max_steps}")

    def cell(self) -> dict:
        return {"width": self.width, "height": self.height, "cameras": "cam_front", "order": self.order,
                "robot_step_s": self.robot_step_s, "human_step_s": self.human_step_s}


def summarise(rows: list[dict]) -> dict:
    """Totals and per-episode means over a policy's episodes (module docstring)."""
    done = [r for r in rows if r["finished"]]
    out = {"episodes": len(rows), "finished": len(done)}
    for key in COUNTS:
        pool = done if key in ("steps", "seconds") else rows
        total = float(sum(r[key] for r in pool)) if pool else None
        out[key] = total
        out[f"{key}_per_episode"] = None if total is None else total / len(pool)
    return out


def human_time_saved(open_rows: list[dict], closed_rows: list[dict]) -> dict:
    """1 − Σ human seconds (open) / Σ human seconds (closed) over the seeds both assembled."""
    closed = {r["seed"]: r for r in closed_rows if r["finished"]}
    pairs = [(r, closed[r["seed"]]) for r in open_rows if r["finished"] and r["seed"] in closed]
    den = sum(c["human_seconds"] for _, c in pairs)
    share = None if not pairs or den <= 0 else 1.0 - sum(o["human_seconds"] for o, _ in pairs) / den
    return {"share": share, "seeds": [o["seed"] for o, _ in pairs]}


def evaluate(model_dir: str | Path, settings: AssemblyClosedLoopSettings, run_episode: Callable[[dict], dict],
             baseline_dir: str | Path | None = None, jobs: int = 1, on_episode=None) -> dict:
    """The episodes seed, seed + 1, ... of MODEL_DIR's policy, of ``baseline_dir``'s (the
    other of oDec-AIRL / Dec-AIRL) and of the scripted expert; ``run_episode`` the cell's
    (`hrcdata.sim.cells.assembly.closed_loop.run_episode`). Both folders are read before
    any episode starts, so a bad one is one line."""
    from hrcdata.irl.closed_loop import run_episodes

    models = [AssemblyModel.load(model_dir)]
    if baseline_dir is not None:
        models.append(AssemblyModel.load(baseline_dir))
        if models[0].closed == models[1].closed:
            kind = "closed-team (the human always present)" if models[0].closed else "open-team"
            raise BadInputError(f"{model_dir} and {baseline_dir} are both {kind} models; the baseline is the other "
                                f"(oDec-AIRL against Dec-AIRL with the human always present)")
    names = {}
    for m in models:
        names[m.model_dir] = f"{m.learner or 'model'}{' (closed)' if m.closed else ''}"
    if len(set(names.values())) < len(names):
        names = {d: f"{n} [{i}]" for i, (d, n) in enumerate(names.items())}
    policies = [(names[m.model_dir], m.table, m.closed) for m in models] + [(EXPERT, None, False)]
    tasks = [{"policy": name, "seed": settings.seed + k, "robot_table": table, "closed": closed,
              "cell": settings.cell(), "max_steps": settings.max_steps}
             for name, table, closed in policies for k in range(settings.episodes)]
    rows = run_episodes(run_episode, tasks, jobs, "policy", "assembly closed-loop", on_episode)
    out = {"model_dir": str(model_dir), "baseline_dir": None if baseline_dir is None else str(baseline_dir),
           "domain": DOMAIN, "settings": dataclasses.asdict(settings), "policies": {}}
    for name, _, closed in policies:
        out["policies"][name] = {"closed": closed, "episodes": rows[name], "total": summarise(rows[name])}
    saved = None
    if len(models) == 2:
        open_name = next(names[m.model_dir] for m in models if not m.closed)
        closed_name = next(names[m.model_dir] for m in models if m.closed)
        saved = {"open": open_name, "closed": closed_name,
                 **human_time_saved(out["policies"][open_name]["episodes"], out["policies"][closed_name]["episodes"])}
    out["human_time_saved"] = saved
    return out
