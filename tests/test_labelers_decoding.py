"""The grammar decoder (labelers.decoding): its Viterbi against a dense reference, and
decisions recovered from noisy frame posteriors against the simulator's truth."""

from __future__ import annotations

import numpy as np
import pytest

from hrcdata.labelers.sorting.decoding import DECISIONS, DecoderConfig, StepModel, _successors, decode, estimate_step_model, \
    frame_log_evidence
from hrcdata.tasks.sorting.mdp import Action, LocalState, decode_state, is_valid_action, next_states


def _random_model(rng, yields=False) -> StepModel:
    k = len(DECISIONS)
    onion, eef = rng.dirichlet(np.ones(4), k), rng.dirichlet(np.ones(4), k)
    return StepModel(onion, eef, rng.uniform(3, 12, 6), {"onion": np.full(4, .25), "eef": np.full(4, .25),
                                                         "action": rng.dirichlet(np.ones(6) * 5)}, yields,
                     min_duration=rng.uniform(1, 12, 6))


def _dense_viterbi(evidence, model, config):
    """Textbook Viterbi over the expanded state space with an explicit transition matrix:
    decision k is a chain of its L[k] frames, the last of which it may stay in."""
    K = len(DECISIONS)
    L = model.chain_lengths(config)
    m = int(L.max())
    n = K * m
    entry = [k * m + m - L[k] for k in range(K)]
    logA = np.full((n, n), -np.inf)
    for k, nxt in enumerate(_successors(model, config)):
        a = DECISIONS[k][1]
        p_end = np.clip(1.0 / max(model.duration[a] - (L[k] - 1), 1.0), 1e-3, 0.999)
        for j in range(m - L[k], m - 1):
            logA[k * m + j, k * m + j + 1] = 0.0
        last = k * m + m - 1
        logA[last, last] = np.log1p(-p_end)
        for k2, p in nxt:
            target = entry[k2]
            value = np.log(p_end) + np.log(p)
            if target == last:  # a chain of one: staying and restarting are one state, keep the better
                logA[last, last] = max(logA[last, last], value)
            else:
                logA[last, target] = max(logA[last, target], value)
    T = len(evidence)
    e = np.repeat(evidence, m, axis=1)
    delta = np.full(n, -np.inf)
    delta[entry] = -np.log(K) + evidence[0]
    back = np.zeros((T, n), int)
    for t in range(1, T):
        scores = delta[:, None] + logA
        back[t] = scores.argmax(0)
        delta = scores.max(0) + e[t]
    path = [int(delta.argmax())]
    for t in range(T - 1, 0, -1):
        path.append(int(back[t, path[-1]]))
    return float(delta.max()), path[::-1]


@pytest.mark.parametrize("min_frames,yields,min_share", [(1, False, 0), (2, True, 0), (3, False, 0), (2, True, 0.5),
                                                        (1, False, 0.7)])
def test_viterbi_finds_the_dense_references_best_path(min_frames, yields, min_share):
    rng = np.random.default_rng(min_frames)
    model = _random_model(rng, yields)
    config = DecoderConfig(min_frames=min_frames, emission_scale=1.0, min_share=min_share)
    L = model.chain_lengths(config)
    assert (L > max(1, min_frames)).any() == (min_share > 0)
    T = 40
    probs = {h: rng.dirichlet(np.ones(c) * 0.5, T) for h, c in (("onion", 4), ("eef", 4), ("action", 6))}
    seen = rng.random(T) > 0.2
    verdicts = rng.integers(0, 3, T)
    evidence = frame_log_evidence(probs, seen, verdicts, model, config)
    best, path = _dense_viterbi(evidence, model, config)
    m = int(L.max())
    decisions = decode(probs, seen, verdicts, model, config)
    # Decisions tile the frames; the reference's path gives the same decisions.
    assert decisions[0].first == 0 and decisions[-1].last == T - 1
    assert all(a.last + 1 == b.first for a, b in zip(decisions, decisions[1:]))
    ref = [DECISIONS[p // m] for p in path]
    ours = [None] * T
    for d in decisions:
        for t in range(d.first, d.last + 1):
            ours[t] = (d.state, d.action)
    assert ours == ref
    # Every decision is valid, lasts at least its chain (but the last), and follows the grammar.
    index = {(s.index, a): k for k, (s, a) in enumerate(DECISIONS)}
    for d in decisions[:-1]:
        assert d.last - d.first + 1 >= L[index[(d.state.index, d.action)]]
    for a, b in zip(decisions, decisions[1:]):
        assert is_valid_action(b.state, b.action)
        follows = {n.index for n in next_states(a.state, a.action)}
        if yields and a.action in (Action.Pick, Action.PlaceOnConveyor):
            follows.add(a.state.index)
        assert b.state.index in follows


def _cell_truth(path):
    from hrcdata.recording import Recording
    with Recording(path) as rec:
        return [m.data for m in sorted(rec.groundtruth(["agents"]), key=lambda m: m.stamp_ns)]


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    pytest.importorskip("pybullet")
    from hrcdata.cli import main

    out = tmp_path_factory.mktemp("rec")
    assert main(["record", "sorting", "--episodes", "2", "--seconds", "60", "--width", "16", "--height", "12",
                 "--jobs", "2", "--quiet", "--out", str(out / "r")]) == 0
    return sorted((out / "r").glob("*.mcap"))


@pytest.fixture(scope="module")
def truth(recordings):
    return [_cell_truth(p) for p in recordings]


def _noisy_posteriors(frames, rng, flip=0.3):
    """One-hot posteriors of the true observed factors and action, a `flip` share of the
    frames replaced by a confident wrong label (a detector-like error), each head alone."""
    T = len(frames)
    out = {}
    for head, c in (("onion", 4), ("eef", 4), ("action", 6)):
        if head == "action":
            labels = np.array([f["action_index"] for f in frames])
        else:
            labels = np.array([getattr(decode_state(f["observed_state_index"]), head) for f in frames])
        wrong = rng.random(T) < flip
        labels = np.where(wrong, (labels + rng.integers(1, c, T)) % c, labels)
        p = np.full((T, c), 0.1 / (c - 1))
        p[np.arange(T), labels] = 0.9
        out[head] = p
    return out


def _true_decisions(frames, agent):
    out, last = [], None
    for t, f in enumerate(frames):
        if f["decision_id"] != last:
            out.append((t, decode_state(f["state_index"]).with_interaction(0), f["action_index"]))
            last = f["decision_id"]
    return out


@pytest.mark.slow
@pytest.mark.parametrize("agent", ["robot", "human"])
def test_decoding_recovers_the_cells_decisions_from_noisy_frames(truth, agent):
    """Step model from episode 0, decoding on episode 1: the decisions found at the true
    decision frames match the truth far better than the per-frame labels do."""
    model = estimate_step_model([[f[agent] for f in truth[0]]], agent)
    frames = [f[agent] for f in truth[1]]
    rng = np.random.default_rng(0)
    probs = _noisy_posteriors(frames, rng, flip=0.2)
    verdicts = np.array([decode_state(f["observed_state_index"]).prediction for f in frames])
    decisions = decode(probs, np.ones(len(frames), bool), verdicts, model, DecoderConfig())
    by_frame = {}
    for d in decisions:
        for t in range(d.first, d.last + 1):
            by_frame[t] = d
    true = _true_decisions(frames, agent)
    # Judge each true decision at its middle frame, as the benchmarks do.
    ends = [t for t, _, _ in true[1:]] + [len(frames)]
    hits_state = hits_action = 0
    for (start, state, action), end in zip(true, ends):
        d = by_frame[(start + end - 1) // 2]
        hits_state += d.state == state
        hits_action += d.action == action
    n = len(true)
    assert n >= 12
    assert hits_action / n >= 0.9 and hits_state / n >= 0.85
    assert abs(len(decisions) - n) <= max(3, 0.15 * n)  # not one decision per flicker
    # The same frames labelled one by one: their argmax is right on ~80 % of the frames only.
    argmax_action = probs["action"].argmax(1)
    assert np.mean(argmax_action == np.array([f["action_index"] for f in frames])) < 0.85


def test_a_step_model_round_trips_and_refuses_another_tasks_table():
    rng = np.random.default_rng(1)
    model = _random_model(rng, True)
    back = StepModel.from_dict(model.to_dict())
    assert np.allclose(back.onion, model.onion) and back.yields
    assert np.allclose(back.min_duration, model.min_duration)
    # A step model written before the shortest durations: every decision's chain is min_frames.
    older = model.to_dict()
    del older["min_duration"]
    older = StepModel.from_dict(older)
    assert older.min_duration is None and (older.chain_lengths(DecoderConfig(min_frames=3)) == 3).all()
    assert (back.chain_lengths(DecoderConfig(min_frames=3)) > 3).any()
    doc = model.to_dict()
    doc["decisions"] = doc["decisions"][:-1]
    with pytest.raises(ValueError, match="step model"):
        StepModel.from_dict(doc)


def test_unseen_frames_carry_no_evidence_and_the_grammar_bridges_them():
    """Detect ... (hidden) ... Inspect: the hidden stretch must hold a Pick (the only way
    from an onion on the belt to one at home), though no frame shows it."""
    model = StepModel(np.full((len(DECISIONS), 4), .25), np.full((len(DECISIONS), 4), .25), np.full(6, 10.0),
                      {"onion": np.full(4, .25), "eef": np.full(4, .25), "action": np.full(6, 1 / 6)})
    T = 30
    act = np.zeros((T, 6)) + 0.02
    act[:10, Action.Detect] = 0.9
    act[20:, Action.Inspect] = 0.9
    probs = {"onion": np.full((T, 4), .25), "eef": np.full((T, 4), .25), "action": act / act.sum(1, keepdims=True)}
    seen = np.ones(T, bool)
    seen[10:20] = False
    decisions = decode(probs, seen, np.zeros(T, int), model, DecoderConfig(emission_scale=1.0))
    assert [Action(d.action).name for d in decisions] == ["Detect", "Pick", "Inspect"]
    assert decisions[1].state == LocalState(1, 3, decisions[1].state.prediction)


@pytest.mark.slow
def test_the_labeler_marks_decisions_it_did_not_see_occluded(recordings, truth):
    """The SA-Net labeler's grammar path on the oracle scene with the human out of view
    in frames [150, 260): decisions seen in too few frames become occluded steps, the
    rest keep their labels; the robot, seen throughout, has no occluded step."""
    from hrcdata.extraction.episodes import _truth_by_stamp, steps_of_labels
    from hrcdata.labelers.sorting.sanet_labeler import SANetLabeler
    from hrcdata.labelers.scene import SceneFrame
    from hrcdata.labelers.sorting.truth import OraclePerception
    from hrcdata.recording import Recording

    with Recording(recordings[1]) as rec:
        scene = OraclePerception().scene_frames(rec)
        by_stamp = _truth_by_stamp(rec)
    scene = [SceneFrame(f.stamp_ns, {**f.hands, "human": None}, f.onions) if 150 <= t < 260 else f
             for t, f in enumerate(scene)]
    frames = {agent: [by_stamp[f.stamp_ns][agent] for f in scene] for agent in ("robot", "human")}
    rng = np.random.default_rng(3)
    probs = {agent: _noisy_posteriors(frames[agent], rng, flip=0.1) for agent in frames}
    labeler = SANetLabeler()  # the shipped weights' step models; the networks are not run here
    labels = labeler.label_posteriors(scene, probs)
    human = [l.action for l in labels["human"]]
    assert all(a == -1 for a in human[160:250]) and sum(a >= 0 for a in human) > 0.6 * len(human)
    assert all(l.action >= 0 for l in labels["robot"])
    ep = steps_of_labels(recordings[1], "sha", [f.stamp_ns for f in scene], labels, by_stamp)
    h = ep.columns["human"]
    hidden = (h["first_ns"] >= scene[160].stamp_ns) & (h["last_ns"] < scene[250].stamp_ns)
    assert hidden.any() and (h["obs_state"][hidden] == -1).all()
    seen = h["obs_state"] >= 0
    assert np.mean(h["obs_action"][seen] == h["gt_action"][seen]) >= 0.9
    assert (ep.columns["robot"]["obs_state"] >= 0).all()


def test_a_pick_that_has_left_the_belt_no_longer_contends_though_its_onion_is_unseen():
    """The human's hand reaches into the belt and leaves it; the onion in its hand is
    never seen (the glove hides it). The robot waiting meanwhile contends with it until
    the hand has left the belt (the onion is lifted: `protocol.contends`), so its Noop
    is an interaction and its Pick, started after, is not."""
    from types import SimpleNamespace

    from hrcdata.labelers.sorting.decoding import Decision
    from hrcdata.labelers.sorting.sanet_labeler import decision_interactions
    from hrcdata.tasks.sorting.mdp import Eef, Onion, Prediction

    n = 20
    looking = LocalState(Onion.Unknown, Eef.AtHome, Prediction.Unknown, 0)
    chosen = LocalState(Onion.OnConveyor, Eef.AtHome, Prediction.Good, 0)
    over_belt = np.zeros(n, bool)
    over_belt[8:12] = True

    def passes(belt):
        return SimpleNamespace(held=np.full(n, False), track=SimpleNamespace(held=np.full(n, -1), over_belt=belt))

    decisions = {"human": [Decision(0, 4, looking, Action.Detect), Decision(5, 19, chosen, Action.Pick)],
                 "robot": [Decision(0, 6, looking, Action.Detect), Decision(7, 12, chosen, Action.Noop),
                           Decision(13, 19, chosen, Action.Pick)]}
    flags = decision_interactions(decisions, {"human": passes(over_belt), "robot": passes(np.zeros(n, bool))})
    assert flags["robot"] == [False, True, False]
    # A hand that has not reached the belt yet, its onion unseen, still contends.
    decisions["robot"][2] = Decision(8, 19, chosen, Action.Pick)
    decisions["robot"][1] = Decision(7, 7, chosen, Action.Noop)
    assert decision_interactions(decisions, {"human": passes(over_belt), "robot": passes(np.zeros(n, bool))})[
        "robot"] == [False, True, True]


def _robot_grips(path):
    from hrcdata.perception.proprioception import robot_gripping
    from hrcdata.recording import Recording

    with Recording(path) as rec:
        stamps = sorted(m.stamp_ns for m in rec.groundtruth(["agents"]))
        return robot_gripping(rec, stamps)


@pytest.mark.slow
def test_the_robots_gripper_keeps_a_placement_the_frames_read_as_the_next_detect(recordings, truth):
    """The robot's gripper from /joint_states is closed through its true Inspects and
    open through its Detects. Frames whose action head reads the second half of every
    placement as the Detect after it (the network's mistake on the real frames: the
    lowering hand looks like the start of the next move) make the decoder end the
    placement early; the closed gripper keeps it to its release. (Placements that the
    episode's end cuts off are left out: with no decision after them, a closed gripper
    fits an Inspect going on better than a placement - the table is per action, and an
    Inspect is closed throughout.)"""
    grips = [_robot_grips(p) for p in recordings]
    frames = [[f["robot"] for f in episode] for episode in truth]
    actions = np.array([f["action_index"] for f in frames[1]])
    assert np.mean(grips[1][actions == Action.Inspect] == 1) >= 0.95
    assert np.mean(grips[1][actions == Action.Detect] == 0) >= 0.95
    counted = estimate_step_model([frames[0]], "robot", gripping=[grips[0]])
    assert counted.gripping[Action.Detect] < 0.05 and counted.gripping[Action.Inspect] > 0.95
    from hrcdata.labelers.sorting.sanet_labeler import SANetLabeler
    model = SANetLabeler().step_models["robot"]   # the shipped one (60 s of episode 0 saw too few placements)
    probs = _noisy_posteriors(frames[1], np.random.default_rng(5), flip=0.1)
    placing = np.isin(actions, [Action.PlaceOnConveyor, Action.PlaceInBin])
    misread = np.zeros(len(actions), bool)
    for start in np.flatnonzero(np.diff(np.r_[0, placing.astype(int)]) == 1):
        if placing[start:].all():
            continue
        end = start + int(np.argmin(placing[start:]))
        misread[(start + end) // 2:end] = True
    misread &= grips[1] == 1   # still holding the onion
    probs["action"][misread] = 0.1 / 5
    probs["action"][misread, Action.Detect] = 0.9
    for head in ("onion", "eef"):   # and where the onion and the hand are, no head can tell
        probs[head][misread] = 0.25
    verdicts = np.array([decode_state(f["observed_state_index"]).prediction for f in frames[1]])
    right = {}
    for name, grip in (("with", grips[1]), ("without", None)):
        found = np.full(len(actions), -1)
        for d in decode(probs, np.ones(len(actions), bool), verdicts, model, DecoderConfig(), grip):
            found[d.first:d.last + 1] = d.action
        right[name] = np.mean(found[misread] == actions[misread])
    assert misread.sum() >= 10
    assert right["with"] >= 0.9 and right["without"] <= 0.5, right


def test_a_step_model_without_a_gripper_table_takes_no_gripper_evidence():
    rng = np.random.default_rng(2)
    model = _random_model(rng, True)
    T = 12
    probs = {h: rng.dirichlet(np.ones(c), T) for h, c in (("onion", 4), ("eef", 4), ("action", 6))}
    seen = np.ones(T, bool)
    seen[4:8] = False
    grip = np.array([1, 1, 0, -1] * 3)
    plain = frame_log_evidence(probs, seen, np.zeros(T, int), model, DecoderConfig())
    assert np.array_equal(frame_log_evidence(probs, seen, np.zeros(T, int), model, DecoderConfig(), grip), plain)
    table = np.array([0.2, 0.01, 0.5, 0.99, 0.8, 0.7])
    import dataclasses
    gripped = dataclasses.replace(model, gripping=table)
    assert np.allclose(StepModel.from_dict(gripped.to_dict()).gripping, table)
    assert np.allclose(StepModel.from_dict(dataclasses.replace(model, reach=table).to_dict()).reach, table)
    inside = np.array([1, 0, -1] * 4)
    assert np.array_equal(frame_log_evidence(probs, seen, np.zeros(T, int), model, DecoderConfig(), None, inside), plain)
    extra = frame_log_evidence(probs, seen, np.zeros(T, int), gripped, DecoderConfig(), grip) - plain
    actions = np.array([a for _, a in DECISIONS])
    closed = np.clip(table[actions], 0.01, 0.99)
    for t in range(T):   # every frame the gripper is known in, seen by the camera or not
        expected = {1: np.log(closed), 0: np.log(1 - closed), -1: np.zeros(len(DECISIONS))}[grip[t]]
        assert np.allclose(extra[t], DecoderConfig().gripper_scale * expected)


def test_an_onion_is_in_reach_inside_the_agents_half_and_pick_window():
    """`regions.in_reach` by hand: the robot's half of the belt is y in [-0.14, 0.05], its
    pick window x in [-0.30, 0.30]; with the belt at 0.1 m/s and 1 s to the grasp, an
    onion at x must reach -0.30 by the grasp (x >= -0.40) and not pass 0.30 after the
    2.5 s wait on top (x <= -0.05)."""
    from hrcdata.tasks.sorting.regions import ROBOT_REGIONS, in_reach

    def reach(x, y):
        return in_reach((x, y, 0.82), ROBOT_REGIONS, 0.1, 1.0)

    assert reach(-0.2, 0.0) and reach(-0.399, -0.1) and reach(-0.051, 0.04)
    assert not reach(-0.41, 0.0) and not reach(-0.04, 0.0)   # before the window / past it by the wait's end
    assert not reach(-0.2, 0.10) and not reach(-0.2, -0.15)  # the human's half / off the belt
    assert in_reach((0.29, 0.0, 0.82), ROBOT_REGIONS, 0.0, 1.0)   # a stopped belt: the window itself


def _onion_points(path):
    from hrcdata.labelers.sorting.truth import truth_onion_points
    from hrcdata.recording import Recording

    with Recording(path) as rec:
        stamps = sorted(m.stamp_ns for m in rec.groundtruth(["agents"]))
        objects = {m.stamp_ns: m.data for m in rec.groundtruth(["objects"])}
    return [truth_onion_points(objects[s]) for s in stamps]


def _still_at_home(frames):
    from hrcdata.tasks.sorting.regions import ROBOT_REGIONS

    hands = np.array([f["hand_position"] for f in frames])
    moved = np.r_[np.inf, np.linalg.norm(np.diff(hands, axis=0), axis=1)]
    return (np.linalg.norm(hands - np.asarray(ROBOT_REGIONS.home), axis=1) < 0.05) & (moved < 0.003)


@pytest.mark.slow
def test_the_onions_in_reach_tell_the_robot_looking_from_waiting(recordings, truth):
    """At rest at home the robot looks the same when it looks for an onion (Detect:
    none it could take yet) and when it waits on its chosen one (Noop, the human
    contending). Frames whose action head reads every still Detect at home as a Noop
    (the network's mistake on the real frames of a long Detect): with whether an onion
    is in the robot's reach (the true onions, `reach.onions_in_reach`) the decoder keeps
    them Detects; without it, most become waits."""
    from hrcdata.labelers.sorting.sanet_labeler import SANetLabeler
    from hrcdata.labelers.sorting.reach import onions_in_reach

    frames = [[f["robot"] for f in episode] for episode in truth]
    reach = [onions_in_reach(_onion_points(p), "robot") for p in recordings]
    counted = estimate_step_model([frames[0]], "robot", reach=[reach[0]])
    assert counted.reach[Action.Noop] > 0.9 and counted.reach[Action.Detect] < 0.7
    actions = np.array([f["action_index"] for f in frames[1]])
    looking = _still_at_home(frames[1]) & (actions == Action.Detect)
    assert np.all(reach[1][_still_at_home(frames[1]) & (actions == Action.Noop)] == 1)  # a wait has its onion in reach
    model = SANetLabeler().step_models["robot"]   # the shipped one, with its reach table
    probs = _noisy_posteriors(frames[1], np.random.default_rng(7), flip=0.1)
    probs["action"][looking] = 0.1 / 5
    probs["action"][looking, Action.Noop] = 0.9
    for head in ("onion", "eef"):
        probs[head][looking] = 0.25
    verdicts = np.array([decode_state(f["observed_state_index"]).prediction for f in frames[1]])
    right = {}
    for name, r in (("with", reach[1]), ("without", None)):
        found = np.full(len(actions), -1)
        for d in decode(probs, np.ones(len(actions), bool), verdicts, model, DecoderConfig(), None, r):
            found[d.first:d.last + 1] = d.action
        right[name] = np.mean(found[looking] == Action.Detect)
    assert looking.sum() >= 10
    assert right["with"] >= 0.8 and right["without"] <= 0.5, right


def test_a_wait_inside_a_yielded_action_is_split_out_as_an_interaction_noop():
    """A robot that yields to the human part-way through a placement stops where its
    hand is and waits: a PlaceOnConveyor with its hand held still in mid-air becomes
    the placement up to the wait, a Noop in the same state through it (in an
    interaction: the robot cuts an action short only there) and the placement again;
    a Detect with the same still stretch, and a placement without one, are kept."""
    from types import SimpleNamespace

    from hrcdata.labelers.sorting.decoding import Decision, split_waits
    from hrcdata.labelers.sorting.sanet_labeler import decision_interactions
    from hrcdata.tasks.sorting.mdp import Eef, Onion, Prediction

    front = LocalState(Onion.InFront, Eef.InFront, Prediction.Good, 0)
    looking = LocalState(Onion.Unknown, Eef.OnConveyor, Prediction.Unknown, 0)
    place = Decision(10, 39, front, Action.PlaceOnConveyor)
    split = split_waits([Decision(0, 9, front, Action.Inspect), place, Decision(40, 59, looking, Action.Detect)],
                        [(20, 29), (45, 50)])
    assert [(d.first, d.last, d.action, d.yielded) for d in split] == [
        (0, 9, Action.Inspect, False), (10, 19, Action.PlaceOnConveyor, False), (20, 29, Action.Noop, True),
        (30, 39, Action.PlaceOnConveyor, False), (40, 59, Action.Detect, False)]
    assert all(d.state == front for d in split[:4])
    assert split_waits([place], [(5, 9), (40, 44)]) == [place]   # waits outside it
    assert [(d.first, d.last) for d in split_waits([place], [(5, 12)])] == [(10, 12), (13, 39)]  # a wait at its start

    n = 60
    quiet = SimpleNamespace(held=np.full(n, False), track=SimpleNamespace(held=np.full(n, -1), over_belt=np.zeros(n, bool)))
    idle = LocalState(Onion.Unknown, Eef.AtHome, Prediction.Unknown, 0)
    flags = decision_interactions({"robot": split, "human": [Decision(0, n - 1, idle, Action.Detect)]},
                                  {"robot": quiet, "human": quiet})
    assert flags["robot"] == [False, False, True, False, False]  # the human is not seen contending: only the yield


def test_the_wait_of_a_robot_that_yields_is_found_where_the_cell_holds_its_hand_still():
    """On the sorting cell's ground truth (eight 2-minute episodes, no rendering), the
    stretches where the robot's hand is held still away from home and the inspection
    pose (`rules.held_still`) are the robot's Noops: the waits after it cut
    a pick or placement short for the human."""
    pytest.importorskip("pybullet")
    from hrcdata.labelers.sorting.rules import RuleLabelerConfig, _features, held_still
    from hrcdata.labelers.scene import SceneFrame
    from hrcdata.sim.cells.sorting.cell import SortingCell, SortingCellConfig
    from hrcdata.tasks.sorting.regions import REGIONS

    found_noop = found = covered = waits = stretches = 0
    poses = np.asarray([REGIONS["robot"].home, REGIONS["robot"].in_front])
    for seed in range(1, 9):
        with SortingCell(SortingCellConfig(width=16, height=12), seed=seed) as cell:
            truths = list(cell.run_task(120.0))
        stamps = [int(round(k * 1e8)) for k in range(len(truths))]
        hands = [np.asarray(t["agents"]["robot"]["hand_position"]) for t in truths]
        actions = np.array([t["agents"]["robot"]["action_index"] for t in truths])
        marked = np.zeros(len(truths), bool)
        track = _features([SceneFrame(stamp, {"robot": h}) for h, stamp in zip(hands, stamps)], "robot",
                          REGIONS["robot"], RuleLabelerConfig())
        for first, last in held_still(track, stamps):
            marked[first:last + 1] = True
            stretches += 1
        away = np.array([np.linalg.norm(poses - h, axis=1).min() >= 0.07 for h in hands])
        wait = (actions == Action.Noop) & away
        found_noop, found = found_noop + int((marked & (actions == Action.Noop)).sum()), found + int(marked.sum())
        covered, waits = covered + int((marked & wait).sum()), waits + int(wait.sum())
    assert stretches >= 3 and waits >= 30, (stretches, waits)
    assert found_noop / found >= 0.85 and covered / waits >= 0.85, (found_noop, found, covered, waits)


def test_the_decoder_follows_the_taskspec_grammar_and_refuses_another_task():
    """The decisions the decoder runs over are the sorting TaskSpec's grammar, brute
    force from the MDP: every consistent state with interaction 0 and each action
    valid in it; every outcome of a decision is a state some decision starts from."""
    import pytest

    from hrcdata.errors import BadInputError
    from hrcdata.labelers.sorting import make_labeler, oracle_perception
    from hrcdata.tasks import task_spec
    from hrcdata.tasks.sorting import mdp

    spec = task_spec("sorting")
    brute = [(mdp.decode_state(i), a) for i in range(mdp.N_LOCAL_STATES)
             for a in range(mdp.N_ACTIONS)
             if mdp.decode_state(i).interaction == 0 and mdp.decode_state(i).is_consistent() and mdp.is_valid_action(mdp.decode_state(i), a)]
    assert DECISIONS == spec.grammar.decisions
    assert [(s.index, a) for s, a in DECISIONS] == [(s.index, a) for s, a in brute]
    starts = {s.index for s, _ in DECISIONS}
    for s, a in DECISIONS:
        for n, p in spec.grammar.transition(s, a):
            assert p > 0 and n.with_interaction(0).index in starts
    assert set(spec.grammar.cut_short) == {mdp.Action.Pick, mdp.Action.PlaceOnConveyor}
    with pytest.raises(BadInputError, match="cannot label the assembly task"):
        make_labeler("rules", "assembly")
    with pytest.raises(BadInputError, match="cannot label"):
        oracle_perception("assembly")
    assert make_labeler("rules", spec).name


def test_a_robot_inspection_far_over_its_fixed_time_before_a_belt_placement_holds_a_wait():
    """The robot inspects for its fixed time, then waits in front holding the onion until
    the human has cleared the belt, then places it there: the long Inspect the network
    sees becomes the Inspect and a Noop in the placement's state (an interaction); an
    Inspect of about the usual time, or one before a bin placement, stays as it is."""
    from hrcdata.labelers.sorting.decoding import Decision, split_front_waits
    from hrcdata.tasks.sorting.mdp import Eef, Onion, Prediction

    model = StepModel(np.full((len(DECISIONS), 4), .25), np.full((len(DECISIONS), 4), .25),
                      np.array([4.0, 30.0, 30.0, 32.0, 19.0, 19.0]), {})
    config = DecoderConfig()
    home = LocalState(Onion.AtHome, Eef.AtHome, Prediction.Unknown, 0)
    front = LocalState(Onion.InFront, Eef.InFront, Prediction.Good, 0)

    def run(inspect_frames, then):
        ds = [Decision(0, 29, home, int(Action.Pick)), Decision(30, 29 + inspect_frames, home, int(Action.Inspect)),
              Decision(30 + inspect_frames, 49 + inspect_frames, front, then)]
        return split_front_waits(ds, model, config)

    waited = run(70, int(Action.PlaceOnConveyor))
    assert [(Action(d.action).name, d.first, d.last, d.yielded) for d in waited] == [
        ("Pick", 0, 29, False), ("Inspect", 30, 61, False), ("Noop", 62, 99, True), ("PlaceOnConveyor", 100, 119, False)]
    assert waited[2].state == front
    assert len(run(38, int(Action.PlaceOnConveyor))) == 3  # within 1.25 x 32 frames: an inspection
    assert len(run(70, int(Action.PlaceInBin))) == 3        # a bin placement never waits for the belt
