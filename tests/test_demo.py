"""`hrcdata demo` end to end on a tiny size: every stage leaves its output, the dataset
comes from the recordings (stamps inside them, ground truth alongside), and the report
agrees with what is on disk."""

import json

import pandas as pd

from hrcdata.cli import main
from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.recording import Recording


def test_demo_records_perceives_extracts_trains_and_reports(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--episodes", "1", "--seconds", "6", "--labeler", "rules",
               "--jobs", "1", "--quiet"])
    assert rc == 0, capsys.readouterr().err
    report = json.loads((out / "report" / "report.json").read_text())
    [recording] = report["recordings"]
    with Recording(recording) as rec:
        stamps = [f.stamp_ns for f in (s["cam_robot"] for s in rec.frames())]
    ds = TrajectoryDataset.read(report["dataset"]["path"])
    assert ds.meta.domain == "sorting-team" and set(ds.steps["agent"]) == {"robot", "human"}
    # Every step is a frame of the recording, not a sample of an MDP.
    assert set(ds.steps["stamp_ns"]) <= set(stamps)
    assert ds.steps["gt_state"].notna().all()
    for agent in ("robot", "human"):
        assert ds.observation_model_for(agent) is not None
    reference = TrajectoryDataset.read(report["dataset"]["reference"])
    assert (reference.steps["obs_state"] == reference.steps["gt_state"]).all()
    tracks = pd.read_parquet(report["tracks"]["path"])
    assert len(tracks) == report["tracks"]["rows"] > 0 and set(tracks["camera"]) <= set(rec.camera_names)
    assert set(report["detection"]["ap50"]) == {"onion_good", "onion_blemished", "glove"}
    for name, model in report["models"].items():
        doc = json.loads((out / "models" / model["path"].split("/models/")[1] / "model.json").read_text())
        assert doc["weights"] == model["weights"] and doc["agent"] == "human"
    files = {p.split("/")[-1] for p in report["files"]}
    assert {"labelling_accuracy.png", "reward_weights.png", "observation_model_human.png", "episode.rrd"} <= files
    for name in files:
        assert (out / "report" / name).stat().st_size > 0
    printed = capsys.readouterr().out
    assert "| detection (classical+blemish) | AP@0.5 glove |" in printed and "mmap-birl (ground truth)" in printed
    assert (out / "report" / "report.md").read_text().strip() in printed


def test_demo_rejects_impossible_sizes_in_one_line(tmp_path, capsys):
    rc = main(["demo", "--out", str(tmp_path / "d"), "--width", "0", "--quiet"])
    err = capsys.readouterr().err
    assert rc != 0 and err.startswith("hrcdata: error:") and err.count("\n") == 1
    assert not (tmp_path / "d").exists()


def test_the_table_says_when_the_humans_steps_are_too_few_for_mmap_birl():
    from hrcdata.cli.demo import PRIOR_REGIME_STEPS, summary_table

    def report(steps):
        return {"detection": {"detector": "classical+blemish", "ap50": {"glove": 0.9}, "blemish_accuracy": 0.9},
                "dataset": {"agents": {"human": {"steps": steps, "occluded_share": 0.1, "accuracy": {"state": 0.5}}}},
                "models": {"mmap-birl": {"ile": 1.0, "lba": 0.5, "feature_names": ["a"], "weights": [1.0],
                                         "true_weights": [1.0]}}}

    assert "prior outweighs the data" in summary_table(report(PRIOR_REGIME_STEPS - 1))
    assert "prior outweighs the data" not in summary_table(report(PRIOR_REGIME_STEPS))
