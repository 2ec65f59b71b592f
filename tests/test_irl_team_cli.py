"""`hrcdata expert sorting-team` and `hrcdata train {dec-airl,central-airl,bc}`: outputs,
resumption and one-line errors."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest
import torch

from hrcdata.cli import main
from hrcdata.cli.train_team import side_checkpoint
from hrcdata.irl import team_metrics
from hrcdata.irl.team_model import TeamPolicy


@pytest.fixture(scope="module")
def team_dataset(tmp_path_factory):
    path = tmp_path_factory.mktemp("team") / "demos"
    assert main(["expert", "sorting-team", "--episodes", "3", "--steps", "30", "--seed", "2", "--noise", "0.1",
                 "--out", str(path)]) == 0
    return path


def _error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hrcdata: error:"), err
    return err[0]


@pytest.mark.parametrize("learner", ["dec-airl", "central-airl", "bc"])
def test_train_writes_policy_tables_that_load_back(learner, team_dataset, tmp_path, capsys):
    out = tmp_path / "model"
    assert main(["train", learner, str(team_dataset), "--out", str(out), "--iterations", "2", "--seed", "1"]) == 0
    captured = capsys.readouterr()
    assert f"{learner} 2/2" in captured.err and "LBA robot" in captured.err  # progress with metrics
    doc = json.loads((out / "model.json").read_text())
    assert doc["learner"] == learner and doc["iterations"] == 2 and doc["config"]["seed"] == 1
    policy = TeamPolicy.load(out)
    assert policy.actor_input == ("global" if learner == "central-airl" else "local")
    robot = pd.read_csv(out / "policy_robot.csv")
    assert list(robot.columns[-6:]) == ["Noop", "Detect", "Pick", "Inspect", "PlaceOnConveyor", "PlaceInBin"]
    np.testing.assert_allclose(robot.iloc[:, -6:].sum(axis=1), 1.0, atol=1e-8)
    # The tables read back score exactly what the trainer recorded.
    lba = team_metrics.learned_behavior_accuracy(policy.tables)
    assert lba == doc["metrics"]["lba"]
    # The final checkpoint is plain data.
    ckpt = torch.load(out / "checkpoint.pt", weights_only=True)
    assert ckpt["learner"] == learner and ckpt["iteration"] == 2
    if learner == "central-airl":
        human = pd.read_csv(out / "policy_human.csv")
        assert list(human.columns[:2]) == ["state", "other_state"] and len(human) == 96 * 96
        row = human[(human.state == 17) & (human.other_state == 45)].iloc[0, 2:].to_numpy(float)
        np.testing.assert_allclose(policy.probabilities("human", 17, other_state=45), row)
        np.testing.assert_allclose(policy.tables[1][45, 17], row)
    else:
        assert len(robot) == 96 and policy.action("robot", 12) == int(np.argmax(robot.iloc[12, 1:]))


def test_cli_resume_continues_bit_identically(team_dataset, tmp_path):
    straight, first, resumed = tmp_path / "straight", tmp_path / "first", tmp_path / "resumed"
    args = ["train", "dec-airl", str(team_dataset), "--quiet"]
    assert main(args + ["--out", str(straight), "--iterations", "3"]) == 0
    assert main(args + ["--out", str(first), "--iterations", "2"]) == 0
    # An interrupted run leaves its checkpoint beside the output; resume from one.
    shutil.copy(first / "checkpoint.pt", side_checkpoint(resumed))
    assert main(args + ["--out", str(resumed), "--iterations", "3", "--resume"]) == 0
    for name in ("policy_robot.csv", "policy_human.csv"):
        assert (straight / name).read_bytes() == (resumed / name).read_bytes()
    assert not side_checkpoint(resumed).exists()


def test_bad_inputs_end_in_one_line(team_dataset, tmp_path, capsys):
    from hrcdata.irl.demos import synthesize_dataset
    from hrcdata.datasets.trajectories import TrajectoryDataset

    forest = tmp_path / "forest"
    synthesize_dataset("forest", 2, 5, seed=0).write(forest)
    assert main(["train", "dec-airl", str(forest), "--out", str(tmp_path / "m")]) == 2
    assert "domain 'forest'" in _error_line(capsys)

    ds = TrajectoryDataset.read(team_dataset)
    robot_only = TrajectoryDataset(ds.meta, ds.steps[ds.steps.agent == "robot"], ds.observation_model)
    robot_only.write(tmp_path / "robot_only")
    assert main(["train", "central-airl", str(tmp_path / "robot_only"), "--out", str(tmp_path / "m")]) == 2
    assert "no steps for agent 'human'" in _error_line(capsys)

    out = tmp_path / "m"
    assert main(["train", "bc", str(team_dataset), "--out", str(out), "--iterations", "1", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["train", "bc", str(team_dataset), "--out", str(out)]) == 2
    assert "exists; pass --overwrite" in _error_line(capsys)

    resumed = tmp_path / "r"
    assert main(["train", "dec-airl", str(team_dataset), "--out", str(resumed), "--resume"]) == 2
    assert "no checkpoint" in _error_line(capsys)
    # Another learner's checkpoint, then a truncated one.
    shutil.copy(out / "checkpoint.pt", side_checkpoint(resumed))
    assert main(["train", "dec-airl", str(team_dataset), "--out", str(resumed), "--resume"]) == 2
    assert "checkpoint of learner 'bc', not 'dec-airl'" in _error_line(capsys)
    data = (out / "checkpoint.pt").read_bytes()
    side_checkpoint(resumed).write_bytes(data[: len(data) // 2])
    assert main(["train", "bc", str(team_dataset), "--out", str(resumed), "--resume"]) == 2
    assert "unreadable checkpoint" in _error_line(capsys)
    assert not resumed.exists()

    assert main(["train", "mmap-birl", str(team_dataset), "--out", str(tmp_path / "x"), "--device", "cuda"]) == 2
    assert "--device applies to dec-airl, central-airl and bc, not mmap-birl" in _error_line(capsys)
    if not torch.cuda.is_available():
        assert main(["train", "dec-airl", str(team_dataset), "--out", str(tmp_path / "g"), "--device", "cuda"]) == 2
        assert "sees no CUDA GPU" in _error_line(capsys)

    assert main(["expert", "sorting-team", "--episodes", "2", "--occlusion", "1.5", "--out", str(tmp_path / "e")]) == 2
    assert "occlusion must be in [0, 1)" in _error_line(capsys)


def test_experiment_dec_airl_writes_csv_and_png(tmp_path, capsys):
    out = tmp_path / "exp"
    args = ["experiment", "dec-airl", "--out", str(out), "--sizes", "100,200", "--seeds", "2", "--learners",
            "central-airl,bc", "--iterations", "1", "--episodes", "5", "--jobs", "1", "--quiet"]
    assert main(args) == 0
    rows = pd.read_csv(out / "dec_airl.csv")
    assert len(rows) == 2 * 2 * 2 and set(rows.learner) == {"central-airl", "bc"}
    assert rows[["lba_robot", "lba_human"]].apply(lambda c: c.between(0, 1)).all().all()
    summary = pd.read_csv(out / "dec_airl_summary.csv")
    for key in ("lba_robot", "adverse_noisy"):
        assert (summary[f"{key}_min"] <= summary[f"{key}_mean"] + 1e-9).all()
        assert (summary[f"{key}_mean"] <= summary[f"{key}_max"] + 1e-9).all()
    assert (out / "dec_airl.png").read_bytes()[:4] == b"\x89PNG"
    assert "load average" in capsys.readouterr().out
    assert main(args) == 2 and "pass --overwrite" in _error_line(capsys)
    assert main(args[:-1] + ["--jobs", "0", "--overwrite"]) == 2 and "--jobs must be an integer >= 1, got 0" in _error_line(capsys)


def test_a_damaged_policy_table_is_refused(team_dataset, tmp_path):
    from hrcdata.errors import BadInputError

    out = tmp_path / "m"
    assert main(["train", "bc", str(team_dataset), "--out", str(out), "--iterations", "1", "--quiet"]) == 0
    table = pd.read_csv(out / "policy_robot.csv")
    table.loc[5, "Noop"] += 0.5
    table.to_csv(out / "policy_robot.csv", index=False)
    with pytest.raises(BadInputError, match="sum to 1"):
        TeamPolicy.load(out)
    table.drop(index=7).to_csv(out / "policy_robot.csv", index=False)
    with pytest.raises(BadInputError, match="95 rows, expected 96"):
        TeamPolicy.load(out)
