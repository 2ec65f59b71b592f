"""`hrcdata demo` end to end on tiny sizes: every stage leaves its output, and the
report agrees with what is on disk."""

import json

import pandas as pd

from hrcdata.cli import main
from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.recording import Recording


def test_demo_writes_recordings_dataset_models_and_report(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--episodes", "2", "--seconds", "1", "--width", "64", "--height", "48",
               "--trajectories", "3", "--length", "30", "--jobs", "1", "--quiet"])
    assert rc == 0, capsys.readouterr().err
    report = json.loads((out / "report.json").read_text())
    assert len(report["record"]["files"]) == 2 and not report["record"]["failures"]
    for rec in report["recordings"]:
        with Recording(rec["path"]) as r:
            assert set(r.camera_names) == {"cam_robot", "cam_human", "cam_overhead"}
        assert rec["synced_frames"] == 10  # 1 s at 10 Hz
        assert set(rec["actions"]) == {"robot", "human"}
    ds = TrajectoryDataset.read(report["dataset"]["path"])
    assert ds.counts()["steps"] == 3 * 30 == report["dataset"]["steps"]
    assert ds.observation_model is not None
    for learner in ("mmap-birl", "map-birl"):
        model = json.loads((out / "models" / learner / "model.json").read_text())
        assert model["weights"] == report["models"][learner]["weights"]
        policy = pd.read_csv(out / "models" / learner / "policy.csv")
        assert len(policy) == ds.meta.n_states * ds.meta.n_actions
        # each state's action probabilities sum to one
        assert (policy.groupby("state")["probability"].sum() - 1).abs().max() < 1e-6
    assert "report:" in capsys.readouterr().out


def test_demo_rejects_impossible_sizes_in_one_line(tmp_path, capsys):
    rc = main(["demo", "--out", str(tmp_path / "d"), "--width", "0", "--quiet"])
    err = capsys.readouterr().err
    assert rc != 0 and err.startswith("hrcdata: error:") and err.count("\n") == 1
    assert not (tmp_path / "d").exists()
