"""The multi-object tracker through a scripted occlusion, and the MOT metrics wrapper."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hrcdata.detectors.appearance import colour_embedding
from hrcdata.detectors.mot_metrics import FrameTracks, evaluate_tracking, iou_matrix
from hrcdata.detectors.tracking import Detection, MultiObjectTracker, TrackerConfig

W, H, FPS = 320, 240, 10
COLOURS = [(200, 150, 80), (180, 110, 60), (150, 70, 60), (60, 120, 200)]


def scripted_sequence(n_frames=80, seed=0, occluder=True):
    """Four discs of different colours, two of them 14 px apart, moving right at
    8-12 px/s on a grey belt; a dark grey bar (a passer-by) sweeps across and hides
    each disc for 1-2 s. Yields (stamp_ns, image, [(object id, box)] visible)."""
    rng = np.random.default_rng(seed)
    starts = np.array([[40.0, 80.0], [40.0, 100.0], [120.0, 160.0], [200.0, 60.0]])
    speeds = np.array([[10.0, 0.0], [10.0, 0.0], [8.0, 1.0], [12.0, -1.0]])
    radius = 6.0
    for k in range(n_frames):
        t = k / FPS
        image = np.full((H, W, 3), 110, np.uint8)
        image += rng.integers(0, 8, image.shape, dtype=np.uint8)
        centres = starts + speeds * t
        for (x, y), colour in zip(centres, COLOURS):
            cv2.circle(image, (int(round(x)), int(round(y))), int(radius), colour, -1, lineType=cv2.LINE_AA)
        # Bar 40 px wide sweeping left to right from t = 1 s at 40 px/s.
        bar = -60 + 40 * (t - 1.0) if occluder else -1e9
        visible = []
        for obj, (x, y) in enumerate(centres):
            if not (bar - 20 - radius < x < bar + 20 + radius):
                visible.append((obj, (x - radius, y - radius, x + radius, y + radius)))
        if occluder and -40 < bar < W + 40:
            cv2.rectangle(image, (int(bar - 20), 0), (int(bar + 20), H), (45, 45, 50), -1)
        yield int(round(k * 1e9 / FPS)), image, visible


def run(config, seed=0, noise_px=0.5):
    rng = np.random.default_rng(seed + 100)
    tracker = MultiObjectTracker(config)
    frames, hidden_frames = [], 0
    for stamp, image, visible in scripted_sequence(seed=seed):
        hidden_frames += 4 - len(visible)
        dets = [Detection(tuple(np.asarray(box) + rng.normal(scale=noise_px, size=4)), 0.9, "onion") for _, box in visible]
        out = tracker.update(dets, stamp, image)
        frames.append(FrameTracks([o for o, _ in visible], np.array([b for _, b in visible]).reshape(-1, 4),
                                  [o.track_id for o in out], np.array([o.box for o in out]).reshape(-1, 4)))
    assert hidden_frames > 40  # the occlusion really happened
    return evaluate_tracking(frames)


def test_identities_survive_the_occlusion():
    metrics = run(TrackerConfig())
    assert metrics["num_switches"] == 0
    assert metrics["idf1"] > 0.95 and metrics["mota"] > 0.9


def test_without_memory_of_lost_tracks_identities_are_lost():
    """The same scene with tracks that die after one missed frame (SORT's default):
    every reappearance is a new id, so the test above can fail."""
    metrics = run(TrackerConfig(max_age_s=0.1, use_appearance=False))
    assert metrics["num_switches"] >= 3 and metrics["idf1"] < 0.85


def _partly_hidden_pair(config: TrackerConfig):
    """Two discs of one colour 24 px apart on a belt moving right at 10 px/s; from
    frame 10 an arm hides the upper part of each for three frames in five, so each box
    jumps between the whole disc and its lower half (what an arm passing between the
    camera and an onion does to its box). Returns the metrics and the frames' count."""
    tracker = MultiObjectTracker(config)
    frames = []
    for k in range(60):
        image = np.full((H, W, 3), 110, np.uint8)
        boxes = []
        for obj, y in enumerate((100.0, 124.0)):
            x = 60.0 + 10.0 * k / FPS
            cv2.circle(image, (int(round(x)), int(round(y))), 8, COLOURS[0], -1, lineType=cv2.LINE_AA)
            top = y if k >= 10 and k % 5 < 3 else y - 8.0
            boxes.append((x - 8.0, top, x + 8.0, y + 8.0))
        out = tracker.update([Detection(b, 0.9, "onion") for b in boxes], int(round(k * 1e9 / FPS)), image)
        frames.append(FrameTracks([0, 1], np.array(boxes), [o.track_id for o in out],
                                  np.array([o.box for o in out]).reshape(-1, 4)))
    return evaluate_tracking(frames)


def test_a_partly_hidden_object_keeps_its_identity():
    """The box jumps back from the half to the whole disc faster than the filter can
    follow; the track that just missed it gets it back in the second round. (The tracker
    that gave the second round only to tracks lost for longer than a frame made new ids
    at every jump back here: IDF1 0.57.)"""
    metrics = _partly_hidden_pair(TrackerConfig())
    assert metrics["num_switches"] == 0 and metrics["idf1"] > 0.95, metrics


def test_a_reacquired_track_restarts_at_rest():
    """Lost for a second, then seen 30 px away: the same id, and no velocity read off the
    jump (the next prediction stays where the object is)."""
    image = np.full((H, W, 3), 110, np.uint8)
    cv2.circle(image, (100, 100), 8, COLOURS[3], -1)
    cv2.circle(image, (130, 100), 8, COLOURS[3], -1)
    tracker = MultiObjectTracker(TrackerConfig(min_hits=1))
    here, there = (92.0, 92.0, 108.0, 108.0), (122.0, 92.0, 138.0, 108.0)
    ids = [tracker.update([Detection(here)], k * 100_000_000, image)[0].track_id for k in range(3)]
    for k in range(3, 13):
        tracker.update([], k * 100_000_000, image)
    again = tracker.update([Detection(there)], 13 * 100_000_000, image)
    assert [o.track_id for o in again] == ids[:1] and len(set(ids)) == 1
    assert np.allclose(tracker.tracks[0].kf.x[4:, 0], 0.0)
    tracker.tracks[0].predict(1.4)
    assert tracker.tracks[0].box == pytest.approx(there)


def test_a_single_false_positive_never_gets_an_id():
    tracker = MultiObjectTracker(TrackerConfig(min_hits=3))
    box = (10.0, 10.0, 22.0, 22.0)
    assert tracker.update([Detection(box)], 0) == []
    assert tracker.update([Detection((200.0, 100.0, 212.0, 112.0))], 100_000_000) == []  # the first one missed
    out = [tracker.update([Detection(box)], k * 100_000_000) for k in range(2, 6)]
    assert [len(o) for o in out] == [0, 0, 1, 1] and out[-1][0].track_id == 1


def test_labels_follow_the_most_confident_votes():
    tracker = MultiObjectTracker(TrackerConfig(min_hits=1))
    labels = ["onion_good", "onion_blemished", "onion_blemished", "onion_good"]
    scores = [0.4, 0.9, 0.8, 0.3]
    out = None
    for k, (label, score) in enumerate(zip(labels, scores)):
        out = tracker.update([Detection((10.0, 10.0, 22.0, 22.0), score, label)], k * 100_000_000)
    assert out[0].label == "onion_good" and out[0].track_label == "onion_blemished"


def test_stamps_must_increase():
    tracker = MultiObjectTracker()
    tracker.update([], 100)
    with pytest.raises(ValueError, match="increase"):
        tracker.update([], 100)


def test_colour_embedding_separates_colours():
    image = np.zeros((40, 80, 3), np.uint8)
    image[:, :40] = (200, 150, 80)
    image[:, 40:] = (60, 120, 200)
    a, b = colour_embedding(image, (5, 5, 35, 35)), colour_embedding(image, (45, 5, 75, 35))
    assert a @ a == pytest.approx(1.0, abs=1e-5) and a @ b < 0.2


def test_iou_and_metrics_on_a_known_case():
    assert iou_matrix([[0, 0, 10, 10]], [[5, 0, 15, 10], [20, 20, 30, 30]]) == pytest.approx(np.array([[1 / 3, 0.0]]))
    box = np.array([[0.0, 0.0, 10.0, 10.0]])
    # Ground truth 1 seen for 4 frames; the tracker calls it 7 twice then 8 twice: one switch.
    frames = [FrameTracks([1], box, [7 if k < 2 else 8], box) for k in range(4)]
    m = evaluate_tracking(frames)
    assert m["num_switches"] == 1 and m["mota"] == pytest.approx(0.75) and m["idf1"] == pytest.approx(0.5)


def test_tentative_detections_are_reported_offline_and_resolved():
    """With report_tentative a track's first frames come under a provisional id that
    resolves to the id it was confirmed under; a one-frame flicker resolves to None."""
    tracker = MultiObjectTracker(TrackerConfig(min_hits=3), report_tentative=True)
    box = (10.0, 10.0, 22.0, 22.0)
    out = [tracker.update([Detection(box)] + ([Detection((200.0, 100.0, 212.0, 112.0))] if k == 1 else []),
                          k * 100_000_000) for k in range(5)]
    ids = [[o.track_id for o in frame] for frame in out]
    first = ids[0][0]
    assert first < 0 and ids[1][0] == first and not out[0][0].confirmed
    assert ids[2:] == [[1], [1], [1]] and out[2][0].confirmed
    assert tracker.resolve(first) == 1 and tracker.resolve(1) == 1
    flicker = ids[1][1]
    assert flicker < 0 and flicker != first and tracker.resolve(flicker) is None
    # Online (the default) the same sequence reports nothing before confirmation.
    online = MultiObjectTracker(TrackerConfig(min_hits=3))
    assert [len(online.update([Detection(box)], k * 100_000_000)) for k in range(4)] == [0, 0, 1, 1]
