"""The trajectory dataset format: round trip, atomic writes, validation of bad input."""

import json

import numpy as np
import pandas as pd
import pytest

from hrcdata.datasets.trajectories import (
    FORMAT, DatasetMeta, StateFactor, TrajectoryDataset, validate_observation_model,
)
from hrcdata.errors import BadInputError


def forest_meta():
    xs = tuple(str(i) for i in range(4))
    return DatasetMeta(domain="forest", agents=("expert",),
                       state_factors=(StateFactor("x", xs), StateFactor("y", xs)),
                       action_names=("N", "E", "W", "S"), provenance={"seed": 3})


def small_dataset(model=None):
    eps = [
        {"obs_state": [0, 1, -1, 5], "obs_action": [1, 2, -1, 0], "gt_state": [0, 1, 4, 5], "gt_action": [1, 2, 3, 0]},
        {"obs_state": [15, 14], "obs_action": [3, -1], "gt_state": [15, 14], "gt_action": [3, 1]},
    ]
    return TrajectoryDataset.from_arrays(forest_meta(), eps, observation_model=model)


def test_mixed_radix_first_factor_fastest():
    meta = forest_meta()
    # forest: index = x + 4*y
    assert meta.state_index((3, 2)) == 3 + 4 * 2
    assert meta.state_values(11) == (3, 2)
    assert all(meta.state_index(meta.state_values(i)) == i for i in range(meta.n_states))
    assert meta.state_name(11) == "(x=3, y=2)"


def test_round_trip_through_parquet(tmp_path):
    S, A = 16, 4
    model = np.full((S * A, S * A), 0.0)
    model[np.arange(S * A), np.arange(S * A)] = 1.0
    ds = small_dataset(model)
    out = ds.write(tmp_path / "ds")
    doc = json.loads((out / "dataset.json").read_text())
    assert doc["format"] == FORMAT and doc["counts"]["steps"] == 6 and doc["counts"]["occluded_steps"] == 1
    # anyone can open it with pandas
    raw = pd.read_parquet(out / "steps.parquet")
    assert list(raw.columns[:3]) == ["episode", "t", "agent"]
    back = TrajectoryDataset.read(out)
    pd.testing.assert_frame_equal(back.steps, ds.steps)
    np.testing.assert_array_equal(back.observation_model, model)
    trajs = back.trajectories()
    assert [len(t) for t in trajs] == [4, 2]
    np.testing.assert_array_equal(trajs[0].occluded, [False, False, True, False])
    np.testing.assert_array_equal(trajs[1].gt_action, [3, 1])


def test_write_is_atomic_and_replaces_old(tmp_path, monkeypatch):
    target = tmp_path / "ds"
    small_dataset().write(target)
    before = (target / "steps.parquet").read_bytes()

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(pd.DataFrame, "to_parquet", boom)
    with pytest.raises(RuntimeError):
        small_dataset().write(target)
    # the old dataset is whole and no temporary folder is left behind
    assert (target / "steps.parquet").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


@pytest.mark.parametrize("mutate, message", [
    (lambda s: s.assign(obs_state=s["obs_state"].where(s["t"] != 0, 99)), "outside the 16 states"),
    (lambda s: s.assign(obs_action=s["obs_action"].where(s["t"] != 0, 4)), "outside the 4 actions"),
    (lambda s: s.assign(agent="ghost"), "not listed"),
    (lambda s: s.iloc[0:0], "no steps"),
    (lambda s: s.drop(columns=["gt_state"]), "lacks columns"),
    (lambda s: s.assign(obs_state=s["obs_state"].astype(float).where(s["t"] != 1, float("nan"))), "missing values"),
    (lambda s: s.assign(obs_state=s["obs_state"].astype(float).where(s["t"] != 1, 2.7)), "whole numbers"),
    (lambda s: s.assign(t=s["t"].where(s["t"] < 2, s["t"] + 10)), "without gaps"),
])
def test_bad_steps_are_one_line_errors(tmp_path, mutate, message):
    ds = small_dataset()
    out = ds.write(tmp_path / "ds")
    mutate(pd.read_parquet(out / "steps.parquet")).to_parquet(out / "steps.parquet", index=False)
    with pytest.raises(BadInputError, match=message) as err:
        TrajectoryDataset.read(out)
    assert "\n" not in str(err.value) and str(out) in str(err.value)


def test_observation_model_rows_must_sum_to_one():
    bad = np.full((64, 64), 1.0 / 64)
    bad[3, 0] += 0.1
    with pytest.raises(BadInputError, match="rows do not sum to 1"):
        validate_observation_model(bad, 16, 4)
    with pytest.raises(BadInputError, match="shape"):
        validate_observation_model(np.eye(10), 16, 4)


def test_read_rejects_non_dataset(tmp_path):
    with pytest.raises(BadInputError, match="not a dataset folder"):
        TrajectoryDataset.read(tmp_path / "nope")
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "dataset.json").write_text(json.dumps({"format": "other/9"}))
    (tmp_path / "d" / "steps.parquet").write_bytes(b"PAR1garbage")
    with pytest.raises(BadInputError, match="is not 'hrcdata.trajectories/1'"):
        TrajectoryDataset.read(tmp_path / "d")


def test_atomic_output_file_keeps_old_file_on_error(tmp_path):
    from hrcdata.fileio import atomic_output_file, write_text_atomically

    target = write_text_atomically(tmp_path / "report.json", "old\n")
    with pytest.raises(ZeroDivisionError):
        with atomic_output_file(target, "w") as f:
            f.write("half")
            1 / 0
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.json"]
    assert (target.stat().st_mode & 0o777) != 0o600  # not mkstemp's private mode


def test_version_1_datasets_still_read_with_the_whole_team_present(tmp_path):
    out = small_dataset().write(tmp_path / "ds")
    doc = json.loads((out / "dataset.json").read_text())
    (out / "dataset.json").write_text(json.dumps({**doc, "format": "hrcdata.trajectories/1"}))
    v1 = pd.read_parquet(out / "steps.parquet").drop(columns=["team", "absent"])
    v1.to_parquet(out / "steps.parquet", index=False)
    back = TrajectoryDataset.read(out)
    assert (back.steps["team"] == 1).all() and not back.steps["absent"].any()
    assert back.steps["team"].dtype == np.int64 and back.counts()["occluded_steps"] == 1
    doc["format"] = FORMAT  # a version 2 table must have the columns
    (out / "dataset.json").write_text(json.dumps(doc))
    with pytest.raises(BadInputError, match=r"lacks columns \['team', 'absent'\]"):
        TrajectoryDataset.read(out)


@pytest.mark.parametrize("mutate, message", [
    (lambda s: s.assign(team=s["team"].where(s["t"] != 1, 0)), "no team of the agents"),
    (lambda s: s.assign(absent=s["t"] == 1), "absent disagrees with team"),
    (lambda s: s.assign(team=s["team"].where(s["t"] != 0, 2), absent=s["t"] == 0), "absent rows carry"),
])
def test_bad_team_columns_are_one_line_errors(tmp_path, mutate, message):
    two = DatasetMeta(domain="forest", agents=("expert", "helper"), state_factors=forest_meta().state_factors,
                      action_names=forest_meta().action_names)
    ds = TrajectoryDataset.from_arrays(two, [{"obs_state": [0, 1], "obs_action": [1, 2]}])
    out = ds.write(tmp_path / "ds")
    mutate(pd.read_parquet(out / "steps.parquet")).to_parquet(out / "steps.parquet", index=False)
    with pytest.raises(BadInputError, match=message) as err:
        TrajectoryDataset.read(out)
    assert "\n" not in str(err.value) and str(out) in str(err.value)
