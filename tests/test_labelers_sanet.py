"""The SA-Net-style labeler: it learns (overfits a small set), its weights round-trip as
data, and `hrcdata labeler train/eval` run end to end on tiny recordings."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from hrcdata.labelers.sorting.sanet import HEADS, SANet, SANetConfig, load_weights, save_weights
from hrcdata.labelers.sorting.sanet_training import ClipSet, evaluate, train_sanet


def _synthetic_clips(n=96, seed=0) -> ClipSet:
    """Frames whose bright square's position says the 'eef' and whose motion says the
    'action': learnable only by looking at the window."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 4, 16, 16), np.float16)
    eef = rng.integers(0, 4, n)
    action = np.zeros(n, np.int64)
    for i in range(n):
        r, c = divmod(int(eef[i]), 2)
        x[i, :3, 8 * r:8 * r + 8, 8 * c:8 * c + 8] = 1.0
        x[i, 3] = (i % 6) / 6.0
        action[i] = i % 6 // 3  # slow ramp up or down of the depth channel, by halves
    targets = {"onion": eef.copy(), "eef": eef, "action": action}
    return ClipSet(x, targets, np.zeros(n, np.int64), np.arange(n, dtype=np.int64))


def test_the_network_learns_a_small_set():
    clips = _synthetic_clips()
    config = SANetConfig(window=1, height=16, width=16, channels=8, epochs=40, batch=32, lr=1e-2, augment=False)
    before = evaluate(SANet(config.channels), clips, np.arange(len(clips.episode)), config)
    model, metrics = train_sanet(clips, config, held_out=clips, progress=False)
    assert metrics["held_out"]["eef"] > max(0.9, before["eef"])
    assert set(metrics["held_out"]) == set(HEADS)


def test_weights_round_trip_as_data_and_refuse_garbage(tmp_path):
    config = SANetConfig(height=16, width=16, channels=8)
    models = {"robot": SANet(8), "human": SANet(8)}
    save_weights(tmp_path / "w.pt", models, config, {"x": 1}, {"robot": "cam_human", "human": "cam_robot"})
    back, cfg, extra = load_weights(tmp_path / "w.pt")
    assert cfg == config and extra["cameras"]["robot"] == "cam_human"
    x = torch.rand(2, config.window, 4, 16, 16)
    for agent in models:
        models[agent].eval()
        for k, v in models[agent](x).items():
            torch.testing.assert_close(v, back[agent](x)[k])
    from hrcdata.errors import BadInputError
    (tmp_path / "bad.pt").write_bytes(b"not a torch file")
    with pytest.raises(BadInputError, match="not readable labeler weights"):
        load_weights(tmp_path / "bad.pt")
    with pytest.raises(BadInputError, match="no such labeler weights file"):
        load_weights(tmp_path / "missing.pt")


@pytest.mark.slow
def test_labeler_cli_trains_and_evaluates_on_tiny_recordings(tmp_path, capsys):
    pytest.importorskip("pybullet")
    from hrcdata.cli import main

    rec = tmp_path / "rec"
    assert main(["record", "sorting", "--episodes", "2", "--seconds", "1.5", "--width", "32", "--height", "24",
                 "--jobs", "1", "--quiet", "--out", str(rec)]) == 0
    files = sorted(str(p) for p in rec.glob("*.mcap"))
    weights = tmp_path / "labeler.pt"
    assert main(["labeler", "train", *files, "--out", str(weights), "--epochs", "1", "--height", "24", "--width", "32",
                 "--channels", "8", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["labeler", "eval", str(weights), files[-1], "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"robot", "human"} and all(0 <= v <= 1 for a in doc.values() for v in a.values())
    assert main(["labeler", "train", *files, "--out", str(weights), "--epochs", "1", "--quiet"]) == 2  # exists
    # The trained weights label a recording through the extraction.
    from hrcdata.extraction import extract_episode
    from hrcdata.labelers.sorting.sanet_labeler import SANetLabeler
    from hrcdata.labelers.sorting.truth import OraclePerception

    episode = extract_episode(files[0], OraclePerception(), SANetLabeler(weights))
    # Weights from before the grammar decoder: one line, then add-step-models mends them.
    import torch

    from hrcdata.errors import BadInputError
    doc = torch.load(weights, weights_only=True)
    doc.pop("step_models")
    torch.save(doc, tmp_path / "old.pt")
    with pytest.raises(BadInputError, match="no step model"):
        SANetLabeler(tmp_path / "old.pt")
    assert SANetLabeler(tmp_path / "old.pt", decoder="frames").decoder == "frames"
    assert main(["labeler", "add-step-models", str(tmp_path / "old.pt"), *files, "--out", str(tmp_path / "new.pt")]) == 0
    assert set(SANetLabeler(tmp_path / "new.pt").step_models) == {"robot", "human"}
    for agent in ("robot", "human"):
        cols = episode.columns[agent]
        assert len(cols["obs_state"]) >= 1 and ((cols["obs_state"] >= -1) & (cols["obs_state"] < 96)).all()
        assert ((cols["confidence"] >= 0) & (cols["confidence"] <= 1)).all()


@pytest.mark.slow
def test_extraction_reads_a_recording_once_and_labels_as_a_second_read_would(tmp_path, monkeypatch):
    """The SA-Net labeler's inputs are gathered during perception's own pass over the
    recording (one read of its frames, not one more per agent), and they are the
    inputs reading the recording again would give: the steps are the same."""
    pytest.importorskip("pybullet")
    from hrcdata.cli import main
    from hrcdata.extraction import extract_episode
    from hrcdata.labelers.sorting.sanet_labeler import SANetLabeler
    from hrcdata.labelers.tracked_scene import make_perception
    from hrcdata.recording import Recording

    rec = tmp_path / "rec"
    assert main(["record", "sorting", "--episodes", "1", "--seconds", "2", "--width", "64", "--height", "48",
                 "--seed", "21", "--jobs", "1", "--quiet", "--out", str(rec)]) == 0
    path = next(rec.glob("*.mcap"))
    labeler, perception = SANetLabeler(), make_perception(detector="classical")
    reads = []
    frames = Recording.frames

    def counted(self, *args, **kwargs):
        reads.append(self.path)
        return frames(self, *args, **kwargs)

    monkeypatch.setattr(Recording, "frames", counted)
    once = extract_episode(path, perception, labeler)
    assert len(reads) == 1
    monkeypatch.delattr(SANetLabeler, "frame_collector")  # the labeler reads the recording on its own
    again = extract_episode(path, perception, labeler)
    assert len(reads) == 1 + 1 + len(labeler.models)
    for agent in ("robot", "human"):
        for column in ("obs_state", "obs_action", "confidence"):
            assert np.array_equal(once.columns[agent][column], again.columns[agent][column])
