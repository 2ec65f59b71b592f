"""Dataset tools: the observation-model estimate, degrade, info (issue 7 §2)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hrcdata.cli import main
from hrcdata.datasets.degrade import degrade_dataset
from hrcdata.datasets.observation_models import estimate_observation_model, factored_model
from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.irl.demos import synthesize_dataset

SIZES, A = (4, 4, 3, 2), 6  # the sorting-team local state and its actions


def _confusion(n, error):
    C = np.full((n, n), error / (n - 1))
    np.fill_diagonal(C, 1 - error)
    return C


def _sample(O, n, rng):
    sa = rng.integers(0, O.shape[0], n)
    cdf = np.cumsum(O[sa], axis=1)
    seen = (cdf < rng.random(n)[:, None] * cdf[:, -1:]).sum(axis=1)
    return sa // A, sa % A, seen // A, seen % A


def test_estimate_converges_to_an_injected_factored_confusion():
    truth = [_confusion(4, 0.1), _confusion(4, 0.05), _confusion(3, 0.3), _confusion(2, 0.02), _confusion(6, 0.15)]
    O = factored_model(SIZES, A, truth)
    rng = np.random.default_rng(0)
    errors = []
    for n in (5_000, 200_000):
        est = estimate_observation_model(["onion", "eef", "prediction", "interaction"], SIZES, A, *_sample(O, n, rng))
        errors.append(np.abs(est.model - O).sum(axis=1).mean())
        rows = est.model.sum(axis=1)
        np.testing.assert_allclose(rows, 1.0, atol=1e-9)
    assert errors[1] < 0.02 and errors[1] < errors[0] / 3
    for (name, C), true in zip(est.confusions.items(), truth):
        np.testing.assert_allclose(C, true, atol=0.01, err_msg=name)
    assert est.error_rates["prediction"] == pytest.approx(0.3, abs=0.005)


def test_estimate_keeps_a_joint_error_the_factored_model_cannot_express():
    O = factored_model(SIZES, A, [_confusion(4, 0.1), _confusion(4, 0.05), _confusion(3, 0.3), _confusion(2, 0.02),
                                  _confusion(6, 0.15)])
    row = 13 * A + 2
    O[row] = 0.0
    O[row, 20 * A + 2] = 1.0  # (s=13, a=2) is always seen as (s=20, a=2)
    est = estimate_observation_model(["onion", "eef", "prediction", "interaction"], SIZES, A,
                                     *_sample(O, 200_000, np.random.default_rng(1)))
    assert est.model[row, 20 * A + 2] > 0.97


def test_estimate_needs_ground_truth():
    from hrcdata.errors import BadInputError
    with pytest.raises(BadInputError, match="no step has both its ground truth and an observation"):
        estimate_observation_model(["x"], (4,), 2, np.full(5, -1), np.zeros(5), np.zeros(5), np.zeros(5))


def test_degrade_occludes_and_corrupts_through_the_given_model(tmp_path):
    ds = synthesize_dataset("sorting-single", 20, 100, occlusion=0.0, noise=0.0, seed=0)
    from hrcdata.irl.domains import get_domain
    O = get_domain("sorting").observation_model(0.3)
    out = degrade_dataset(ds, occlusion=0.25, noise_model=O, seed=3)
    steps = out.steps
    assert steps["occluded"].mean() == pytest.approx(0.25, abs=0.01)
    visible = steps[~steps["occluded"]]
    flipped = (visible["obs_state"] != visible["gt_state"]).mean()
    # a known prediction is flipped with 0.3; about two thirds of the expert's steps have one
    states = visible["gt_state"].to_numpy()
    known = (states // 16) < 2
    assert flipped == pytest.approx(0.3 * known.mean(), abs=0.02)
    np.testing.assert_array_equal(out.observation_model, O)
    again = degrade_dataset(ds, occlusion=0.25, noise_model=O, seed=3)
    assert again.steps.equals(out.steps)  # same seed, same data
    block = degrade_dataset(ds, occlusion=0.3, occlusion_mode="block", seed=1)
    for _, ep in block.steps.groupby("episode"):
        hidden = np.flatnonzero(ep["occluded"].to_numpy())
        assert len(hidden) == 30 and hidden[-1] - hidden[0] == 29


def test_obs_model_degrade_and_info_cli(tmp_path, capsys):
    src = synthesize_dataset("sorting-single", 30, 120, occlusion=0.1, noise=0.3, seed=2).write(tmp_path / "ds")
    assert main(["obs-model", str(src)]) == 0
    out = capsys.readouterr().out
    assert "seen wrong:" in out and "pred" in out
    ds = TrajectoryDataset.read(src)
    assert "observation_model" in ds.meta.provenance
    assert (src / "observation_model.png").read_bytes()[:4] == b"\x89PNG"
    # The estimate recovers the injected 30 % flip of a known prediction (pred values: Bad, Good, Unknown).
    err = ds.meta.provenance["observation_model"]["expert"]["error_rates"]["pred"]
    visible = ds.steps[~ds.steps["occluded"]]
    known = ((visible["gt_state"].to_numpy() // 16) < 2).mean()
    assert err == pytest.approx(0.3 * known, abs=0.03)
    O = ds.observation_model
    bad_home, good_home = 0 + 4 * (3 + 4 * 0), 0 + 4 * (3 + 4 * 1)  # (OnConveyor, AtHome, Bad / Good)
    pick = 3
    assert O[bad_home * 5 + pick, good_home * 5 + pick] == pytest.approx(0.3, abs=0.06)
    assert main(["degrade", str(src), "--occlusion", "0.3", "--model", "estimated", "--out", str(tmp_path / "d2")]) == 0
    capsys.readouterr()
    assert main(["info", str(tmp_path / "d2"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["agents"]["expert"]["occluded_share"] == pytest.approx(0.3, abs=0.02)
    assert doc["provenance"]["degraded"][-1]["occlusion"] == 0.3
    assert main(["info", str(tmp_path / "d2")]) == 0
    assert "occluded" in capsys.readouterr().out
    assert main(["degrade", str(src), "--out", str(src / "inside")]) == 2
    assert "lies inside the input" in capsys.readouterr().err
