"""Recordings -> sorting-team datasets, through the oracle perception (true positions,
so these tests are about the extraction itself: steps, ground truth, batches, resume,
occlusion, Dask)."""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.extraction import (EpisodeSteps, Pipeline, PipelineOptions, extract_batch, extract_episode,
                                      groundtruth_episode, load_episode, save_episode, to_dataset)
from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.labelers.scene import SceneFrame
from hrcdata.labelers.sorting.rules import RuleLabeler
from hrcdata.labelers.sorting.truth import OraclePerception


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    pytest.importorskip("pybullet")
    from hrcdata.cli import main

    out = tmp_path_factory.mktemp("rec")
    assert main(["record", "sorting", "--episodes", "2", "--seconds", "25", "--width", "16", "--height", "12",
                 "--jobs", "2", "--quiet", "--out", str(out / "r")]) == 0
    return sorted((out / "r").glob("*.mcap"))


@pytest.mark.slow
def test_extracted_steps_carry_ground_truth_and_form_a_valid_dataset(recordings, tmp_path):
    batch = extract_batch(recordings, Pipeline(perception="oracle"), jobs=1)
    assert not batch.failures and len(batch.episodes) == 2
    ds = to_dataset(batch.episodes, {"generator": "test"})
    back = TrajectoryDataset.read(ds.write(tmp_path / "ds"))
    assert back.meta.domain == "sorting-team" and set(back.steps["agent"]) == {"robot", "human"}
    assert back.steps["gt_state"].notna().all() and len(back.meta.provenance["recordings"]) == 2
    for agent in ("robot", "human"):
        rows = back.steps[back.steps["agent"] == agent]
        assert (rows["obs_action"] == rows["gt_action"]).mean() > 0.8
        for _, episode in rows.groupby("episode"):
            assert (episode["stamp_ns"].diff().dropna() > 0).all()
    # The ground-truth trajectories of the same episode go through the same step rule.
    truth = groundtruth_episode(recordings[0])
    assert abs(len(truth.columns["human"]["obs_state"]) - len(batch.episodes[0].columns["human"]["obs_state"])) <= 3


class _HidingPerception(OraclePerception):
    """The oracle with the human out of view in frames [a, b)."""

    def __init__(self, a, b):
        super().__init__()
        self.a, self.b = a, b

    def scene_frames(self, recording, rig=None, on_synced=None):
        frames = super().scene_frames(recording, rig, on_synced)
        return [SceneFrame(f.stamp_ns, {**f.hands, "human": None}, f.onions) if self.a <= t < self.b else f
                for t, f in enumerate(frames)]


@pytest.mark.slow
def test_an_unseen_agent_gives_occluded_steps(recordings):
    ep = extract_episode(recordings[0], _HidingPerception(100, 160), RuleLabeler())
    human = ep.columns["human"]
    hidden = (human["stamp_ns"] >= ep_stamp(recordings[0], 100)) & (human["stamp_ns"] < ep_stamp(recordings[0], 160))
    assert hidden.any() and (human["obs_state"][hidden] == -1).all() and (human["obs_action"][hidden] == -1).all()
    assert (human["gt_state"][hidden] >= 0).all()  # the truth is still known there
    robot = ep.columns["robot"]
    assert (robot["obs_state"] >= 0).all()  # the robot was seen throughout


def ep_stamp(path, index):
    from hrcdata.recording import Recording
    with Recording(path) as rec:
        stamps = [m.stamp_ns for m in rec.groundtruth(["agents"])]
    return stamps[index]


@pytest.mark.slow
def test_a_batch_goes_on_past_a_bad_recording_and_resumes_by_content(recordings, tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(recordings[0].read_bytes()[:5000])  # truncated
    cache = tmp_path / "cache"
    done = []
    first = extract_batch([recordings[0], bad, recordings[1]], Pipeline(perception="oracle"), jobs=2, cache_dir=cache,
                          on_done=lambda p, err: done.append(p))
    assert len(first.episodes) == 2 and len(first.failures) == 1 and "truncated" in first.failures[0][1]
    assert len(done) == 3
    again = extract_batch(recordings, Pipeline(perception="oracle"), jobs=1, cache_dir=cache, resume=True)
    assert again.reused == 2
    a, b = to_dataset(first.episodes, {}), to_dataset(again.episodes, {})
    assert a.steps.equals(b.steps)
    other = extract_batch(recordings, Pipeline(perception="oracle", config=type(Pipeline().config)(min_frames=4)),
                          jobs=1, cache_dir=cache, resume=True)
    assert other.reused == 0  # another setting is another result


def test_episode_steps_round_trip_without_pickles(tmp_path):
    ep = EpisodeSteps("x.mcap", "ab" * 32, 10, {"robot": {"obs_state": np.arange(3), "confidence": np.ones(3)}}, True)
    save_episode(tmp_path / "e.npz", ep)
    back = load_episode(tmp_path / "e.npz")
    assert back.path == "x.mcap" and back.frames == 10 and back.has_groundtruth
    np.testing.assert_array_equal(back.columns["robot"]["obs_state"], np.arange(3))


@pytest.mark.slow
def test_dask_gives_the_same_dataset_bytes_as_the_local_pool(recordings, tmp_path):
    pytest.importorskip("distributed")
    from hrcdata.parallel import Executor

    local = extract_batch(recordings, Pipeline(perception="oracle"), jobs=2)
    dask = extract_batch(recordings, Pipeline(perception="oracle"), jobs=2, executor=Executor("dask", "local"))
    pa = to_dataset(local.episodes, {}).write(tmp_path / "a") / "steps.parquet"
    pb = to_dataset(dask.episodes, {}).write(tmp_path / "b") / "steps.parquet"
    assert pa.read_bytes() == pb.read_bytes()


def test_the_cells_true_steps_are_the_tabular_team_mdps_expert(recordings):
    """What MMAP-BIRL learns from: every true step of the cell's scripted agents, through
    the step rule, is a valid action of the sorting-team MDP in its state, the action
    the MDP's expert takes there, and leads to a state the agent's MDP gives a positive
    probability (the robot's belt actions cut short by the human included). So a poor
    reward learned from the cell's truth is a matter of data size (BENCHMARKS), not of
    the cell and the MDP disagreeing."""
    from hrcdata.irl.domains import get_domain
    from hrcdata.tasks import sorting as S

    T = {agent: get_domain("sorting-team").for_agent(agent).mdp.T for agent in S.AGENTS}
    for path in recordings:
        truth = groundtruth_episode(path)
        for agent in S.AGENTS:
            states, actions = truth.columns[agent]["gt_state"], truth.columns[agent]["gt_action"]
            assert len(states) >= 5
            policy = S.expert_policy_table(agent)
            for k, (s, a) in enumerate(zip(states, actions)):
                state = S.decode_state(int(s))
                assert S.is_valid_action(state, int(a)) and policy[s] == a, (agent, k, state.names(), S.ACTIONS[a])
                if k + 1 < len(states):
                    assert T[agent][s, a, states[k + 1]] > 0, (agent, k, state.names(), S.ACTIONS[a])


def test_resume_tells_pipelines_apart_by_the_content_of_their_weights(tmp_path):
    """New weights under the same name (a new release's shipped ones) make a new key,
    so `extract --resume` never reuses steps labelled by the old network."""
    weights = tmp_path / "sanet.pt"
    weights.write_bytes(b"one")
    pipeline = Pipeline(perception="detector", labeler="sanet", options=PipelineOptions(labeler_weights=str(weights)))
    assert weights in pipeline.weight_files() and len(pipeline.weight_files()) == 2   # + the blemish classifier
    before = pipeline.key()
    weights.write_bytes(b"two")
    assert pipeline.key() != before
    assert Pipeline(perception="oracle").weight_files() == []


def test_decision_recall_judges_each_true_step_by_the_extracted_step_at_its_middle():
    from hrcdata.extraction import decision_recall, step_accuracy

    def episode(spans, states, actions):
        cols = {"obs_state": np.array(states), "obs_action": np.array(actions),
                "gt_state": np.array(states), "gt_action": np.array(actions),
                "stamp_ns": np.array([(a + b) // 2 for a, b in spans]),
                "first_ns": np.array([a for a, _ in spans]), "last_ns": np.array([b for _, b in spans])}
        return EpisodeSteps("x", "sha", 10, {"robot": cols, "human": cols}, True)

    truth = episode([(0, 9), (10, 19), (20, 29), (30, 39)], [1, 2, 3, 4], [1, 2, 3, 4])
    # One extracted step swallows the first two true ones; the last true one falls in an occluded step.
    merged = episode([(0, 19), (20, 29), (30, 39)], [1, 3, -1], [1, 3, -1])
    merged.columns["robot"]["gt_state"] = np.array([1, 3, 4])
    merged.columns["robot"]["gt_action"] = np.array([1, 3, 4])
    got = decision_recall([merged], [truth])["robot"]
    assert got == {"true_steps": 4, "found": 0.75, "state": 2 / 3, "action": 2 / 3}
    # Per extracted step the same extraction looks perfect on what it shows (the swallowed step's
    # truth at its middle frame is the first decision's): the recall is what tells.
    assert step_accuracy([merged])["robot"]["action"] == 1.0
