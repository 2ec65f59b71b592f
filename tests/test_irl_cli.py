"""`hrcdata train` and `hrcdata experiment occlusion`: outputs and one-line errors."""

import csv
import json

import numpy as np
import pytest

from hrcdata.cli import main
from hrcdata.irl.demos import synthesize_dataset
from hrcdata.irl.domains import get_domain


@pytest.fixture(scope="module")
def forest_dataset(tmp_path_factory):
    path = tmp_path_factory.mktemp("data") / "forest"
    synthesize_dataset("forest", 4, 12, occlusion=0.2, noise=0.3, seed=0).write(path)
    return path


@pytest.mark.parametrize("learner", ["mmap-birl", "map-birl", "hidden-data-em"])
def test_train_writes_model_and_policy(learner, forest_dataset, tmp_path, capsys):
    out = tmp_path / "model"
    rc = main(["train", learner, str(forest_dataset), "--out", str(out), "--seed", "1", "--quiet"])
    assert rc == 0
    doc = json.loads((out / "model.json").read_text())
    assert doc["learner"] == learner and len(doc["weights"]) == 3
    assert doc["hyperparameters"]["beta"] == 0.3 and doc["iterations"] >= 1 and doc["fit_time_s"] > 0
    assert 0.0 <= doc["metrics"]["lba"] <= 1.0
    rows = list(csv.DictReader(open(out / "policy.csv")))
    assert len(rows) == 16 * 4 and rows[0]["state"] == "(x=0, y=0)" and rows[0]["action"] == "N"
    per_state = np.array([float(r["probability"]) for r in rows]).reshape(16, 4).sum(axis=1)
    np.testing.assert_allclose(per_state, 1.0, atol=1e-8)
    printed = capsys.readouterr().out
    assert "ILE" in printed and "LBA" in printed


def test_train_on_a_custom_npz_domain(tmp_path, capsys):
    forest = get_domain("forest").mdp
    npz = forest.save_npz(tmp_path / "mine.npz")
    ds = synthesize_dataset("custom", 3, 10, occlusion=0.1, noise=0.0, seed=0, mdp_path=str(npz))
    ds.write(tmp_path / "d")
    assert main(["train", "map-birl", str(tmp_path / "d"), "--out", str(tmp_path / "m"), "--quiet"]) == 0
    assert main(["train", "mmap-birl", str(tmp_path / "d"), "--mdp", str(npz), "--q", "optimal",
                 "--out", str(tmp_path / "m2"), "--quiet"]) == 0
    assert json.loads((tmp_path / "m2" / "model.json").read_text())["hyperparameters"]["q"] == "optimal"


def _error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hrcdata: error:")
    return err[0]


def test_bad_mdp_file_is_one_line(tmp_path, forest_dataset, capsys):
    forest = get_domain("forest").mdp
    T = forest.T.copy()
    T[3, 1] *= 0.5
    np.savez(tmp_path / "bad.npz", T=T, features=forest.features, gamma=0.99, start=forest.start)
    rc = main(["train", "mmap-birl", str(forest_dataset), "--mdp", str(tmp_path / "bad.npz"), "--out",
               str(tmp_path / "m")])
    assert rc == 2 and "do not sum to 1" in _error_line(capsys)
    np.savez(tmp_path / "shape.npz", T=forest.T, features=forest.features[:, :2], gamma=0.99, start=forest.start)
    rc = main(["train", "mmap-birl", str(forest_dataset), "--mdp", str(tmp_path / "shape.npz"), "--out",
               str(tmp_path / "m")])
    assert rc == 2 and "features have shape" in _error_line(capsys)
    assert not (tmp_path / "m").exists()


def test_dataset_outside_the_mdp_is_one_line(tmp_path, forest_dataset, capsys):
    small = get_domain("forest").mdp
    from hrcdata.irl.mdp import TabularMDP
    tiny = TabularMDP(T=np.full((4, 4, 4), 0.25), features=small.features[:4], gamma=0.9, start=np.full(4, 0.25))
    tiny.save_npz(tmp_path / "tiny.npz")
    rc = main(["train", "map-birl", str(forest_dataset), "--mdp", str(tmp_path / "tiny.npz"), "--out",
               str(tmp_path / "m")])
    assert rc == 2 and "states: dataset 16, MDP 4; the MDP must have exactly" in _error_line(capsys)


def test_bad_observation_model_and_all_occluded_are_one_line(tmp_path, capsys):
    ds = synthesize_dataset("forest", 2, 6, occlusion=0.0, noise=0.3, seed=0)
    path = ds.write(tmp_path / "d")
    O = np.load(path / "observation_model.npy")
    O[0, 0] += 0.5
    np.save(path / "observation_model.npy", O)
    assert main(["train", "mmap-birl", str(path), "--out", str(tmp_path / "m")]) == 2
    assert "do not sum to 1" in _error_line(capsys)

    from hrcdata.datasets.trajectories import TrajectoryDataset
    steps = ds.steps.copy()
    steps.loc[steps["episode"] == 0, ["obs_state", "obs_action"]] = -1
    steps["occluded"] = steps["obs_state"] < 0
    TrajectoryDataset(ds.meta, steps, ds.observation_model).write(tmp_path / "hidden")
    assert main(["train", "mmap-birl", str(tmp_path / "hidden"), "--out", str(tmp_path / "m")]) == 2
    assert "occluded at every step" in _error_line(capsys)


def test_experiment_quick_writes_csv_and_plots(tmp_path, capsys):
    rc = main(["experiment", "occlusion", "--domain", "forest", "--quick", "--batches", "2", "--jobs", "1",
               "--methods", "mmap-birl,map-birl", "--out", str(tmp_path)])
    assert rc == 0
    summary = list(csv.DictReader(open(tmp_path / "occlusion_forest_summary.csv")))
    # 2 occlusion levels × 2 noise levels + 2 noise-panel levels, for 2 methods.
    assert len(summary) == (2 * 2 + 2) * 2 and all(r["batches"] == "2" for r in summary)
    for name in ("forest_ile_vs_occlusion.png", "forest_ile_vs_noise.png", "forest_time_vs_occlusion.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_experiment_occlusion_mode_cover_names_its_outputs(tmp_path):
    rc = main(["experiment", "occlusion", "--domain", "forest", "--quick", "--batches", "1", "--jobs", "1",
               "--methods", "map-birl", "--occlusion-mode", "cover", "--no-noise-panel", "--out", str(tmp_path)])
    assert rc == 0
    rows = list(csv.DictReader(open(tmp_path / "occlusion_forest_cover.csv")))
    assert {r["occlusion_mode"] for r in rows} == {"cover"}
    # The realised share is recorded: 0.1 × 15 = 1.5 rounds half up to 2 of 15 steps.
    assert {round(float(r["occluded_share"]), 4) for r in rows if r["occlusion"] == "0.1"} == {round(2 / 15, 4)}
    assert (tmp_path / "forest_cover_ile_vs_occlusion.png").exists()


def test_train_refuses_options_a_learner_does_not_take(tmp_path, forest_dataset, capsys):
    # hidden-data-em runs one EM; --starts must not be silently ignored
    out = tmp_path / "m"
    assert main(["train", "hidden-data-em", str(forest_dataset), "--starts", "3", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hrcdata: error: --starts applies to") and err.count("\n") == 1
    assert not out.exists()


def test_experiment_true_weights_replace_the_demonstrator(tmp_path, capsys):
    rc = main(["experiment", "occlusion", "--domain", "forest", "--quick", "--batches", "1", "--jobs", "1",
               "--methods", "map-birl", "--no-noise-panel", "--true-weights=-0.5,-1,0.1", "--out", str(tmp_path)])
    assert rc == 0
    # Named apart from a default run, so one OUT holds both.
    rows = list(csv.DictReader(open(tmp_path / "occlusion_forest_w-0.5_-1_0.1.csv")))
    assert {r["true_weights"] for r in rows} == {"-0.5 -1 0.1"}
    summary = list(csv.DictReader(open(tmp_path / "occlusion_forest_w-0.5_-1_0.1_summary.csv")))
    assert {r["true_weights"] for r in summary} == {"-0.5 -1 0.1"}
    assert (tmp_path / "forest_w-0.5_-1_0.1_ile_vs_occlusion.png").exists()
    assert not (tmp_path / "occlusion_forest.csv").exists()
    # Each row is scored against the given weights: recompute one from its learned weights.
    from hrcdata.irl.metrics import evaluate
    mdp = get_domain("forest").with_true_weights([-0.5, -1.0, 0.1]).mdp
    r = rows[0]
    ile = evaluate(mdp, np.array([float(w) for w in r["weights"].split()]))["ile"]
    assert float(r["ile"]) == pytest.approx(ile, rel=1e-6)
    assert float(r["ile"]) > 1.0  # the text's weights make the goal cheap: the learned reward's policy differs
    capsys.readouterr()

    for bad, says in (("-0.5,-1", "has 3 features (2 true weights given)"),
                      ("a,b,c", "--true-weights must be comma-separated numbers"),
                      ("nan,1,1", "true weights must be finite"),
                      ("5", "has 3 features (1 true weight given)")):
        assert main(["experiment", "occlusion", "--domain", "forest", "--quick", "--batches", "1", "--jobs", "1",
                     f"--true-weights={bad}", "--out", str(tmp_path / "bad")]) == 2
        err = capsys.readouterr().err
        assert says in err and err.count("\n") == 1
    assert not (tmp_path / "bad").exists()
