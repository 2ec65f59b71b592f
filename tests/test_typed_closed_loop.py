"""The closed loop in the typed sorting cell (`hrcdata.irl.typed_closed_loop`, `hrcdata
evaluate closed-loop` on a sorting-typed model): a model folder whose robot table is the
domain's expert (`sorting_typed.expert_actions`, built here independently of the cell)
drives the Panda tick for tick as the cell's scripted typed robot does; a table that
never signals keeps the robot collaborative; bad input is one line."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from hrcdata.cli import main
from hrcdata.irl import sorting_typed as T
from hrcdata.irl.team_model import MODEL_FILE, MODEL_FORMAT
from hrcdata.irl.typed_closed_loop import TypedClosedLoopSettings, evaluate
from hrcdata.sim.cells.sorting.typed import TypedSortingCell, TypedSortingCellConfig

BINS = np.linspace(0, 1, 11)


def _write_model(path, robot_actions: np.ndarray, learner: str) -> None:
    """A sorting-typed model folder with robot_actions [384 states, 11 bins] as one-hot rows."""
    path.mkdir()
    for agent, actions in (("robot", robot_actions), ("human", np.zeros_like(robot_actions))):
        frame = pd.DataFrame({"state": np.repeat(np.arange(T.N_STATES), len(BINS)),
                              "belief": np.tile(BINS, T.N_STATES)})
        onehot = np.eye(T.N_ACTIONS)[actions.ravel()]
        for a, name in enumerate(T.ACTIONS):
            frame[name] = onehot[:, a]
        frame.to_csv(path / f"policy_{agent}.csv", index=False)
    doc = {"format": MODEL_FORMAT, "learner": learner, "domain": T.NAME, "agents": list(T.AGENTS),
           "belief_bins": list(BINS), "policy_files": {a: f"policy_{a}.csv" for a in T.AGENTS}}
    (path / MODEL_FILE).write_text(json.dumps(doc))


def _expert_table() -> np.ndarray:
    """The expert robot's action in every typed robot state at every bin's belief (its
    action does not depend on the human's state: any one will do)."""
    states = np.arange(T.N_STATES)
    out = np.zeros((T.N_STATES, len(BINS)), dtype=np.int64)
    for k, b in enumerate(BINS):
        joint = np.stack([states, np.zeros_like(states)], axis=1)
        out[:, k] = T.expert_actions(joint, np.full(len(states), b))[:, T.ROBOT]
    return out


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    root = tmp_path_factory.mktemp("typed_cl")
    expert = _expert_table()
    _write_model(root / "expert_table", expert, "expert-table")
    never = np.where(np.isin(expert, T.SIGNALS["robot"]), int(T.S.Action.Noop), expert)
    _write_model(root / "never_signals", never, "never-signals")
    return root


def test_the_experts_table_drives_the_cell_as_its_scripted_robot(models):
    settings = TypedClosedLoopSettings(episodes=2, seconds=45.0, seed=1)
    out = evaluate(models / "expert_table", settings, TypedSortingCell, TypedSortingCellConfig,
                   baseline_dir=models / "never_signals")
    learned, expert = out["policies"]["expert-table"], out["policies"]["expert"]
    for a, b in zip(learned["episodes"], expert["episodes"]):
        assert {k: v for k, v in a.items() if k != "policy"} == {k: v for k, v in b.items() if k != "policy"}
    # The human tires within 45 s on these seeds (1, 2) and the scripted robot speeds up.
    assert expert["total"]["robot_signals"] > 0 and expert["total"]["robot_super_share"] > 0
    never = out["policies"]["never-signals"]["total"]
    assert never["robot_signals"] == 0 and never["robot_super_share"] == 0.0
    assert never["invalid_actions"] == 0 and learned["total"]["invalid_actions"] == 0


def test_cli_runs_a_typed_model_and_refuses_bad_input(models, tmp_path, capsys):
    args = ["evaluate", "closed-loop", str(models / "never_signals"), "--episodes", "1", "--seconds", "20",
            "--jobs", "1", "--quiet"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "typed sorting cell" in out and "never-signals (1 episodes): sorted" in out and "expert (1 episodes)" in out
    assert main(args + ["--noise", "0.2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--noise: not for a sorting-typed model" in err[0]
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / MODEL_FILE).write_text((models / "never_signals" / MODEL_FILE).read_text())
    pd.read_csv(models / "never_signals" / "policy_robot.csv").head(10).to_csv(broken / "policy_robot.csv",
                                                                              index=False)
    assert main(["evaluate", "closed-loop", str(broken), "--episodes", "1", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "384 x 11 rows; got 10 rows" in err[0]
