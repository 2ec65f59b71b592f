"""An observation model estimated elsewhere (issue 29, s. 2): `hrcdata obs-model DATASET
--from OTHER_DATASET` and `hrcdata train ... --observation-model PATH`, for a real rig's
dataset that has no ground truth to estimate its own from."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from hrcdata.cli import main
from hrcdata.datasets.degrade import degrade_dataset
from hrcdata.datasets.observation_models import (estimate_dataset_models, factored_model, file_digests,
                                                 model_digest)
from hrcdata.datasets.trajectories import DatasetMeta, StateFactor, TrajectoryDataset
from hrcdata.irl.demos import synthesize_dataset
from hrcdata.irl.team_data import expert_team_dataset

SIZES, A = (4, 4, 3, 2), 6  # the sorting-team local state and its actions


def _confusion(n, error):
    C = np.full((n, n), error / (n - 1))
    np.fill_diagonal(C, 1 - error)
    return C


def _noise(errors):
    """A factored model with these error rates per factor (onion, eef, prediction, interaction, action)."""
    return factored_model(SIZES, A, [_confusion(n, e) for n, e in zip([*SIZES, A], errors)])


NOISE = {"robot": _noise([0.02, 0.02, 0.06, 0.04, 0.03]), "human": _noise([0.0, 0.0, 0.02, 0.04, 0.0])}


def _team(seed, episodes=4, max_steps=30):
    """Expert team episodes degraded at an extracted dataset's noise, each agent its own."""
    clean = expert_team_dataset(episodes, seed=seed, max_steps=max_steps)
    return degrade_dataset(clean, occlusion=0.1, noise_model=NOISE, seed=seed)


def _without_truth(ds):
    """The dataset as a real rig's: observations only, no ground truth, no model."""
    steps = ds.steps.copy()
    steps["gt_state"], steps["gt_action"] = pd.NA, pd.NA
    return TrajectoryDataset(ds.meta, steps, None)


def _error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hrcdata: error:"), err
    return err[0]


@pytest.fixture
def sim_and_real(tmp_path):
    """OTHER: a simulated cell's dataset with ground truth; DATASET: other episodes without it."""
    return _team(1).write(tmp_path / "sim"), _without_truth(_team(2)).write(tmp_path / "real")


def test_carried_model_is_the_estimate_on_the_other_dataset(sim_and_real, capsys):
    sim, real = sim_and_real
    digests = file_digests(sim)
    assert main(["obs-model", str(real), "--from", str(sim)]) == 0
    out = capsys.readouterr().out
    assert "carried over from" in out and "robot:" in out and "human:" in out
    _, expected = estimate_dataset_models(TrajectoryDataset.read(sim))
    ds = TrajectoryDataset.read(real)
    assert ds.steps["gt_state"].isna().all()  # the real steps stay as they were
    for agent in ("robot", "human"):
        model = ds.observation_model_for(agent)
        np.testing.assert_array_equal(model, expected[agent].model)
        record = ds.meta.provenance["observation_model"][agent]
        assert record["carried_over"] is True and record["model_from"] == "its ground truth"
        assert record["from_dataset"] == str(sim) and record["from_agent"] == agent
        assert record["from_sha256"] == digests and set(digests) >= {"dataset.json", "steps.parquet"}
        assert record["model_sha256"] == model_digest(model)
        assert record["estimated_from_steps"] == expected[agent].steps
        assert (real / f"observation_model_{agent}.png").read_bytes()[:4] == b"\x89PNG"
    assert file_digests(sim) == digests  # OTHER is only read


def test_a_stored_model_is_carried_where_the_other_has_no_truth(sim_and_real, tmp_path, capsys):
    sim, real = sim_and_real
    assert main(["obs-model", str(real), "--from", str(sim)]) == 0
    stored = TrajectoryDataset.read(real)
    third = _without_truth(_team(3)).write(tmp_path / "third")
    assert main(["obs-model", str(third), "--from", str(real), "--agent", "human"]) == 0
    assert "its stored model" in capsys.readouterr().out
    ds = TrajectoryDataset.read(third)
    np.testing.assert_array_equal(ds.observation_model_for("human"), stored.observation_model_for("human"))
    assert ds.observation_model_for("robot") is None  # --agent human: only the human's
    record = ds.meta.provenance["observation_model"]["human"]
    assert record["model_from"] == "its stored model" and record["carried_over"] is True
    # The chain: the stored model's own record says it came from the simulated cell.
    assert record["stored_model_provenance"]["from_dataset"] == str(sim)


def test_a_dataset_without_truth_needs_from(sim_and_real, capsys):
    _, real = sim_and_real
    assert main(["obs-model", str(real)]) == 2
    line = _error_line(capsys)
    assert "no step has both its ground truth and an observation" in line and "--from OTHER_DATASET" in line


def test_what_cannot_serve_is_refused_in_one_line(sim_and_real, tmp_path, capsys):
    sim, real = sim_and_real
    forest = synthesize_dataset("forest", 3, 10, seed=1).write(tmp_path / "forest")
    assert main(["obs-model", str(real), "--from", str(forest)]) == 2
    assert "'forest' dataset" in _error_line(capsys)
    human_only = synthesize_dataset("sorting-team", 3, 20, noise=0.1, seed=1, agent="human").write(tmp_path / "human")
    assert main(["obs-model", str(real), "--from", str(human_only)]) == 2
    assert "has no agent 'robot'" in _error_line(capsys)
    assert main(["obs-model", str(real), "--from", str(human_only), "--agent", "human"]) == 0  # the agent both have
    capsys.readouterr()
    bare = _without_truth(_team(4)).write(tmp_path / "bare")  # neither ground truth nor a model
    assert main(["obs-model", str(real), "--from", str(bare)]) == 2
    assert "neither steps with ground truth nor a stored observation model" in _error_line(capsys)
    sizes = []
    for n in (3, 4):
        meta = DatasetMeta("custom", ("expert",), (StateFactor("state", tuple(range(n))),), ("a", "b"),
                           mdp_path="mdp.npz")
        sizes.append(TrajectoryDataset.from_arrays(meta, [{"obs_state": [0, 1], "obs_action": [0, 1],
                                                           "gt_state": [0, 1], "gt_action": [0, 0]}])
                     .write(tmp_path / f"custom{n}"))
    assert main(["obs-model", str(sizes[1]), "--from", str(sizes[0])]) == 2
    assert "has 3 states and" in _error_line(capsys)


def test_train_uses_the_model_given(sim_and_real, tmp_path, capsys, monkeypatch):
    sim, real = sim_and_real
    import hrcdata.irl.common as common

    seen = []
    original = common.encode_observations

    def spy(states, actions, n_states, n_actions, observation_model=None):
        seen.append(observation_model)
        return original(states, actions, n_states, n_actions, observation_model)

    monkeypatch.setattr(common, "encode_observations", spy)
    stored = TrajectoryDataset.read(sim).observation_model_for("human")  # degrade stored the noise it added
    np.testing.assert_array_equal(stored, NOISE["human"])
    for learner in ("mmap-birl", "hidden-data-em"):
        out = tmp_path / f"model-{learner}"
        assert main(["train", learner, str(real), "--agent", "human", "--observation-model", str(sim),
                     "--max-iter", "20", "--out", str(out), "--quiet"]) == 0
        np.testing.assert_array_equal(seen[-1], stored)  # the learner's input model is the one given
        doc = json.loads((out / "model.json").read_text())["observation_model"]
        assert doc["from_dataset"] == str(sim) and doc["from_agent"] == "human"
        assert doc["model_sha256"] == model_digest(stored) and doc["from_sha256"] == file_digests(sim)
        assert doc["replaces"].startswith("none")  # the real dataset had no model
    capsys.readouterr()
    npy = tmp_path / "human.npy"
    np.save(npy, NOISE["robot"])
    assert main(["train", "mmap-birl", str(real), "--agent", "human", "--observation-model", str(npy),
                 "--max-iter", "20", "--out", str(tmp_path / "from-file"), "--quiet"]) == 0
    np.testing.assert_array_equal(seen[-1], NOISE["robot"])
    assert json.loads((tmp_path / "from-file" / "model.json").read_text())["observation_model"]["from_file"] == str(npy)
    capsys.readouterr()
    assert main(["train", "map-birl", str(real), "--agent", "human", "--observation-model", str(sim),
                 "--out", str(tmp_path / "m")]) == 2
    assert "applies to mmap-birl and hidden-data-em, not map-birl" in _error_line(capsys)
    forest = synthesize_dataset("forest", 3, 10, seed=1).write(tmp_path / "forest")
    assert main(["train", "mmap-birl", str(real), "--agent", "human", "--observation-model", str(forest),
                 "--out", str(tmp_path / "m")]) == 2
    assert "'forest' dataset" in _error_line(capsys)
    assert main(["train", "mmap-birl", str(real), "--agent", "human", "--observation-model", str(real),
                 "--out", str(tmp_path / "m")]) == 2
    assert "has no observation model for agent 'human'" in _error_line(capsys)
