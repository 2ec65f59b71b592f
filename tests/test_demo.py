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
    rc = main(["demo", "--out", str(out), "--episodes", "2", "--seconds", "6", "--labeler", "rules",
               "--team-iterations", "2", "--jobs", "1", "--quiet"])
    assert rc == 0, capsys.readouterr().err
    report = json.loads((out / "report" / "report.json").read_text())
    # Two episodes recorded and extracted, the first one's recording kept, the other deleted.
    [recording] = report["recordings"]
    assert [p.name for p in (out / "recordings").glob("*.mcap")] == ["sorting_0_000.mcap"]
    assert [e["index"] for e in report["episodes"]] == [0, 1] and not any(e["error"] for e in report["episodes"])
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
    # The figures the demo reports: the prior alone beside the learners, the team learner
    # (trained, or why not), steps per true decision, each stage's share, the folder's size.
    assert report["prior_only"]["ile"] > 0 and 0 <= report["prior_only"]["lba"] <= 1
    team = report["team_models"]["dec-airl"]
    assert set(team.get("lba", {})) == {"robot", "human"} or team["error"]
    assert set(report["decision_recall"]) == {"robot", "human"}
    from hrcdata.cli.demo_report import stage_shares
    shares = stage_shares(report)
    assert {"record", "extract", "perceive", "train", "report"} <= set(shares) and abs(sum(shares.values()) - 1) < 0.05
    assert 0 < report["size_mib"] < 300
    # The occlusion flag is scored against the cell's visibility truth, every step.
    occ = report["occlusion"]
    assert occ["steps"] == len(ds.steps) and occ["flagged"] == int(ds.steps["occluded"].sum())
    assert {"precision", "recall", "tp", "fp", "fn", "truly_occluded"} <= set(occ)
    printed = capsys.readouterr().out
    assert printed.count("MMAP-BIRL") >= 1 and "Short of its targets:" in printed   # 2 x 6 s: too few steps, said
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


def test_the_headline_says_what_was_learned_and_each_target_missed():
    from hrcdata.cli.demo_report import headline, shortfalls

    def report(steps, lba, ile, minutes, occlusion=None):
        return {"dataset": {"agents": {"human": {"steps": steps}}},
                "models": {"mmap-birl": {"ile": ile, "lba": lba}, "map-birl": {"ile": 7.1, "lba": 0.72}},
                "prior_only": {"ile": 362.56, "lba": 0.292, "weight": -1.0},
                "team_models": {"dec-airl": {"lba": {"robot": 0.86, "human": 0.95}, "iterations": 20}},
                "occlusion": occlusion or {}, "wall_s": 60 * minutes, "size_mib": 120.0}

    good = report(130, 1.0, 0.0, 6.5, {"precision": 0.95, "recall": 0.93, "true_occluded": 12})
    assert shortfalls(good) == []
    said = headline(good)
    assert said.startswith("From 130 of the human's steps") and "recovered a reward" in said
    assert "every target met" in said and "86% (robot)" in said
    bad = report(100, 0.7, 200.0, 9.0, {"precision": 0.8, "recall": 0.95, "true_occluded": 3})
    missed = shortfalls(bad)
    assert len(missed) == 5, missed   # steps, LBA, ILE over half the prior's, occlusion precision, time
    said = headline(bad)
    assert "Short of its targets:" in said and "100 extracted steps (target 120)" in said
    assert "only 70% of the states" in said and "precision is 0.80" in said and "9.0 min" in said
    assert "no step was occluded" in shortfalls(report(130, 1.0, 0.0, 5, {"precision": None, "true_occluded": 0}))
