"""Frame posteriors -> the most likely sequence of decisions under the task's grammar.

Labelling each frame on its own and cutting the video where the label changes turns
every mislabelled stretch into a decision of its own and reads a decision state off
frames where the hand is between regions (BENCHMARKS.md, issue 7: 155 steps found for
86 true ones, state right on fewer than half). An annotator instead knows the task:
after a Pick the onion is at home, a Pick cannot follow a Pick, a PlaceInBin leaves
the hand at the bin. `decode` applies that knowledge the way a speech recogniser
applies a grammar: a hidden Markov model whose hidden variable in each frame is the
agent's decision (decision state s with interaction 0, the action a under way, valid
in s), decoded with Viterbi.

- Transitions (per frame): a decision lasts at least its chain of frames
  (`StepModel.chain_lengths`: `min_frames`, or half the shortest whole step of its
  action in the training recordings where longer - a Detect lifts the hand, brings it
  home and looks, which takes a second and more, never the 2 frames a mislabelled
  stretch spans - except the robot's Pick and PlaceOnConveyor, which the human may cut
  short), then ends with probability 1 / (its mean remaining duration in frames,
  `StepModel.duration`). It is followed by a decision (s', a') with s' an outcome of
  `mdp.transition(s, a)` (with its outcome probability; the robot may also be cut
  short by the human, `protocol.robot_yields`, and decide again in the same state)
  and a' uniform over the actions valid in s'. Nothing about which action an expert
  would choose enters: the labels must not be pulled towards the expert the learners
  are to recover.
- Emissions: the SA-Net heads' posteriors of the frame's observed (instantaneous)
  onion location, end-effector location and action, as scaled likelihoods q(c | x) /
  prior(c)^prior_power (the hybrid HMM's rule), the observed factors marginalised over
  how often each value shows during (s, a) (`StepModel.onion`, `.eef`: counts from the
  training recordings' ground truth); the detector's verdict on the onion in focus
  (`predictions`) as evidence for the prediction factor. All of it scaled by
  `emission_scale` (neighbouring frames' windows overlap: their evidence is not
  independent). A frame where the agent is not seen carries no evidence: the grammar
  and the durations carry the decision through. Where the agent has a gripper (the
  robot's /joint_states, `perception.proprioception`), whether it is closed in a frame
  weighs for the actions that hold an onion that long (`StepModel.gripping`, per
  action, scaled by `gripper_scale`), seen by a camera or not. And whether any camera
  sees an onion in the agent's reach (`labelers.sorting.reach.reach_frames`, the cell's pick
  window) weighs per action too (`StepModel.reach`, scaled by `reach_scale`; the
  robot's only: it is the agent that waits): a robot at rest at home with no onion it
  could take is looking (Detect), not waiting on its chosen onion (Noop) - the two
  look alike to the network. An onion put back on the belt is no onion it could take
  (the cell lets no hand take it again; `rules.returned_onions` follows it down the
  belt), however long it rides through the reach.
- After decoding, `split_waits`: where the robot's hand is held still in mid-air
  inside a Pick or a PlaceOnConveyor (`rules.held_still`), it yielded to the
  human and waits there; the stretch becomes a Noop in the same state, between the
  action and the action again (the network, trained on few such waits, reads the
  still arm as the action going on). Then `split_front_waits`: a robot's Inspect
  that lasts well over the inspection's fixed time and is followed by a
  PlaceOnConveyor waited in front, holding the onion, for the human to clear the belt
  (the human has priority at the belt: `hrcdata.tasks.sorting.protocol`); the rest becomes a
  Noop in an interaction, as the ground truth has that wait. The rule reads a duration,
  not what an expert would do.

The interaction factor is left to the caller (it needs both agents); `decode` returns
the decisions with interaction 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrcdata.labelers.sorting.task import grammar, mdp

Action, LocalState, Prediction, decode_state = mdp.Action, mdp.LocalState, mdp.Prediction, mdp.decode_state
EEF_LOCATIONS, ONION_LOCATIONS, N_ACTIONS = mdp.EEF_LOCATIONS, mdp.ONION_LOCATIONS, mdp.N_ACTIONS

N_ONION, N_EEF = len(ONION_LOCATIONS), len(EEF_LOCATIONS)
MODEL_FORMAT = "hrcdata.step-model/1"
PRIOR_FLOOR = 0.02
GRIPPER_FLOOR = 0.01  # no action is sure never (or always) to close the gripper: joints misread too
REACH_FLOOR = 0.05    # nor sure to have an onion in reach: the cameras miss onions (counted from the truth)


# The task's grammar (`TaskSpec.grammar`): each decision (state with interaction 0, an
# action valid in it), in the order a step model's rows follow.
DECISIONS: tuple[tuple[LocalState, int], ...] = grammar.decisions
_INDEX = grammar.index()
_DECISION_KEYS = [[s.index, a] for s, a in DECISIONS]  # how a stored step model names its rows


@dataclass(frozen=True)
class StepModel:
    """How decisions look frame by frame, for one agent (counted from ground truth).

    onion[k, o], eef[k, e]: P(observed onion o / end-effector e in a frame | decision
    DECISIONS[k]); duration[a]: mean frames of a step of action a; priors: frame label
    frequency per SA-Net head; min_duration[a]: the 5th percentile of the frames a step
    of action a lasts when it is not cut short (None in step models made before it)."""

    onion: np.ndarray      # [len(DECISIONS), 4]
    eef: np.ndarray        # [len(DECISIONS), 4]
    duration: np.ndarray   # [6]
    priors: dict           # head -> [classes]
    yields: bool = False   # the agent is cut short by the other (the robot)
    min_duration: np.ndarray | None = None  # [6]
    # gripping[a]: P(the gripper is closed in a frame | action a), over all the action's
    # decisions (None in step models made before it, and for an agent without a gripper)
    gripping: np.ndarray | None = None  # [6]
    # reach[a]: P(an onion is in the agent's reach in a frame | action a) (None in step
    # models made before it)
    reach: np.ndarray | None = None  # [6]

    def to_dict(self) -> dict:
        doc = {"format": MODEL_FORMAT, "decisions": _DECISION_KEYS,
               "onion": self.onion.tolist(), "eef": self.eef.tolist(), "duration": self.duration.tolist(),
               "priors": {k: list(map(float, v)) for k, v in self.priors.items()}, "yields": self.yields}
        if self.min_duration is not None:
            doc["min_duration"] = self.min_duration.tolist()
        if self.gripping is not None:
            doc["gripping"] = self.gripping.tolist()
        if self.reach is not None:
            doc["reach"] = self.reach.tolist()
        return doc

    @classmethod
    def from_dict(cls, doc: dict) -> "StepModel":
        if doc.get("format") != MODEL_FORMAT or doc.get("decisions") != _DECISION_KEYS:
            raise ValueError(f"not a {MODEL_FORMAT} step model of this task")
        shortest, gripping, reach = doc.get("min_duration"), doc.get("gripping"), doc.get("reach")
        for name, table in (("min_duration", shortest), ("gripping", gripping), ("reach", reach)):
            if table is not None and len(table) != N_ACTIONS:
                raise ValueError(f"{name} has {len(table)} entries for {N_ACTIONS} actions")
        return cls(np.asarray(doc["onion"], float), np.asarray(doc["eef"], float), np.asarray(doc["duration"], float),
                   {k: np.asarray(v, float) for k, v in doc["priors"].items()}, bool(doc["yields"]),
                   None if shortest is None else np.asarray(shortest, float),
                   None if gripping is None else np.asarray(gripping, float),
                   None if reach is None else np.asarray(reach, float))

    def chain_lengths(self, config: "DecoderConfig") -> np.ndarray:
        """[len(DECISIONS)] the fewest frames each decision lasts in decoding: `min_frames`,
        or `min_share` of its action's `min_duration` where longer; an action the agent
        can be cut short in (the robot's Pick and PlaceOnConveyor) keeps `min_frames`."""
        floor = max(1, config.min_frames)
        lengths = np.full(len(DECISIONS), floor, np.int64)
        if self.min_duration is None or config.min_share <= 0:
            return lengths
        for k, (_, a) in enumerate(DECISIONS):
            if self.yields and a in grammar.cut_short:
                continue
            lengths[k] = max(floor, int(np.floor(config.min_share * self.min_duration[a])))
        return lengths


def estimate_step_model(truth_episodes: list[list[dict]], agent: str, smoothing: float = 1.0,
                        prior_counts: float = 4.0, gripping: list[np.ndarray] | None = None,
                        reach: list[np.ndarray] | None = None) -> StepModel:
    """A StepModel from the /groundtruth/agents entries of `agent`, frame by frame, one
    list per episode: counts, Laplace-smoothed, plus `prior_counts` pseudo-frames that
    split the observed factor between its value in the decision state and in the
    action's outcome (what a decision never seen in training falls back on).
    `gripping`: per episode, the agent's gripper in each frame (1 closed, 0 open, -1 not
    known; `proprioception.robot_gripping`), counted per action: whether the gripper
    holds something is the action's (a Detect never, an Inspect always), and counting
    it per decision would let the closed gripper vote on the prediction factor through
    the training expert's habits. `reach`: per episode, whether an onion was in the
    agent's reach in each frame (`reach.onions_in_reach` of the true onion positions),
    counted per action the same way."""
    onion = np.full((len(DECISIONS), N_ONION), smoothing)
    eef = np.full((len(DECISIONS), N_EEF), smoothing)
    for k, (s, a) in enumerate(DECISIONS):  # the task's own prior: the hand goes from s to the outcome
        outcomes = [n for n, _ in grammar.transition(s, a)]
        for table, value in ((onion, lambda x: x.onion), (eef, lambda x: x.eef)):
            table[k, value(s)] += prior_counts / 2
            for n in outcomes:
                table[k, value(n)] += prior_counts / 2 / len(outcomes)
    lengths: dict[int, list[int]] = {a: [] for a in range(N_ACTIONS)}
    whole: dict[int, list[int]] = {a: [] for a in range(N_ACTIONS)}  # runs not cut short
    heads = {"onion": np.full(N_ONION, smoothing), "eef": np.full(N_EEF, smoothing),
             "action": np.full(N_ACTIONS, smoothing)}
    grips = np.full((N_ACTIONS, 2), smoothing)  # [open, closed] frames per action
    reaches = np.full((N_ACTIONS, 2), smoothing)  # [none in reach, one in reach] frames per action
    for e, frames in enumerate(truth_episodes):
        run, last, prev_action, started = 0, None, 0, False
        for i, t in enumerate(frames):
            s = decode_state(t["state_index"]).with_interaction(0)
            a = int(t["action_index"])
            if gripping is not None and gripping[e][i] >= 0:
                grips[a, int(gripping[e][i])] += 1
            if reach is not None and reach[e][i] >= 0:
                reaches[a, int(reach[e][i])] += 1
            k = _INDEX.get((s.index, a))
            observed = decode_state(t["observed_state_index"])
            if k is not None:
                onion[k, observed.onion] += 1
                eef[k, observed.eef] += 1
            heads["onion"][observed.onion] += 1
            heads["eef"][observed.eef] += 1
            heads["action"][a] += 1
            decision = t.get("decision_id", (s.index, a))
            if decision == last:
                run += 1
            else:
                if last is not None:
                    lengths[prev_action].append(run)
                    if not t.get("interrupted", False) and started:
                        whole[prev_action].append(run)
                started = last is not None  # the episode's first step began before the recording
                run, last, prev_action = 1, decision, a
        # (the episode's last step is cut by the recording's end: a duration, not a whole one)
        if last is not None:
            lengths[prev_action].append(run)
    duration = np.array([np.mean(lengths[a]) if lengths[a] else 10.0 for a in range(N_ACTIONS)])
    shortest = np.array([np.percentile(whole[a], 5) if whole[a] else 1.0 for a in range(N_ACTIONS)])
    return StepModel(onion / onion.sum(1, keepdims=True), eef / eef.sum(1, keepdims=True), duration,
                     {k: v / v.sum() for k, v in heads.items()}, yields=agent == "robot", min_duration=shortest,
                     gripping=None if gripping is None else grips[:, 1] / grips.sum(1),
                     reach=None if reach is None else reaches[:, 1] / reaches.sum(1))


@dataclass(frozen=True)
class DecoderConfig:
    """The decoder's settings. emission_scale and prior_power were chosen on two held-out
    development episodes (seed 101, `tools/bench_decoder.py --grid`; BENCHMARKS.md): at
    0.3 and above every stretch the network mislabels becomes a decision again, at 0.04
    and below short decisions (the robot's waits) vanish; dividing by the label prior
    (the hybrid HMM's rule) measured worse: the network was trained class-balanced.
    min_share was chosen on eleven development episodes (seeds 101, 103, 102): 0 (every
    decision at least min_frames, the decoder before) / 0.2 / 0.35 / 0.5 / 0.7 / 0.9 gave
    the robot's step state 0.765 / 0.770 / 0.789 / 0.843 / 0.839 / 0.850, the human's
    0.942-0.947; 0.5 leaves room for steps a little shorter than the training's.
    gripper_scale on the same episodes: 0 (no gripper) / 0.3 / 0.5 / 0.7 / 1 / 1.5 gave
    the robot's step state 0.868 / 0.882 / 0.896 / 0.896 / 0.900 / 0.894.
    reach_scale on 22 development episodes (BENCHMARKS.md, "An onion in the robot's
    reach"): 0 / 0.3 / 0.6 / 1 gave the robot's step state 0.915 / 0.912 / 0.920 / 0.914
    on fourteen of them and 0.857 / 0.879 / 0.879 / 0.881 on the other eight."""

    min_frames: int = 2            # shortest decision, frames
    min_share: float = 0.5         # and at least this share of its action's `StepModel.min_duration`
    emission_scale: float = 0.15   # weight of a frame's evidence (overlapping windows)
    prior_power: float = 0.0       # posteriors divided by prior^power (the hybrid HMM rule at 1)
    verdict_accuracy: float = 0.8  # P(the detector's verdict = the agent's belief)
    gripper_scale: float = 1.0     # weight of a frame's gripper state (where the agent has one)
    reach_scale: float = 0.6       # weight of whether an onion is in the agent's reach in a frame
    yield_probability: float = 0.05
    # A robot's Inspect longer than this times its mean (`StepModel.duration`) before a
    # PlaceOnConveyor holds a wait in front (`split_front_waits`): the cell's inspection
    # takes a fixed time, 28-39 frames of 10 Hz over 22 true Inspects (mean 33; the
    # step model's 32.4), so 1.25 leaves the slack of a decoded boundary.
    front_wait_share: float = 1.25


@dataclass(frozen=True)
class Decision:
    first: int
    last: int
    state: LocalState      # interaction 0
    action: int
    # a Noop the robot waits in, in an interaction: after it cut its action short
    # (`split_waits`), or in front before placing on the belt (`split_front_waits`)
    yielded: bool = False


def _successors(model: StepModel, config: DecoderConfig) -> list[list[tuple[int, float]]]:
    """For each decision k, [(k', probability)] of the decision that follows it."""
    out = []
    for s, a in DECISIONS:
        outcomes = [(n, p) for n, p in grammar.transition(s, a)]
        if model.yields and a in grammar.cut_short and grammar.yields(s.with_interaction(1), a):
            outcomes = [(n, p * (1 - config.yield_probability)) for n, p in outcomes] + [(s, config.yield_probability)]
        nxt: dict[int, float] = {}
        for n, p in outcomes:
            n = n.with_interaction(0)
            valid = [b for b in range(N_ACTIONS) if (n.index, b) in _INDEX]
            for b in valid:
                k = _INDEX[(n.index, b)]
                nxt[k] = nxt.get(k, 0.0) + p / len(valid)
        out.append(sorted(nxt.items()))
    return out


def frame_log_evidence(probs: dict[str, np.ndarray], seen: np.ndarray, predictions: np.ndarray,
                       model: StepModel, config: DecoderConfig, gripping: np.ndarray | None = None,
                       reach: np.ndarray | None = None) -> np.ndarray:
    """[T, len(DECISIONS)] log evidence of each frame for each decision (0 where unseen,
    but for the gripper); `gripping` ([T] 1 closed, 0 open, -1 not known) adds the step
    model's `gripping` table of each decision's action, weighted by `gripper_scale` (the
    gripper is read off the robot's joints, seen by no camera: it counts in every frame
    it is known); `reach` ([T] 1 an onion in the agent's reach, 0 none, -1 not known)
    the step model's `reach` table, weighted by `reach_scale` (the onions are the
    scene's, not the agent's: it counts whether the agent is seen or not)."""
    T = len(seen)
    out = np.zeros((T, len(DECISIONS)))
    actions = np.array([a for _, a in DECISIONS])
    if gripping is not None and model.gripping is not None:
        gripping = np.asarray(gripping)
        closed = np.clip(model.gripping[actions], GRIPPER_FLOOR, 1.0 - GRIPPER_FLOOR)
        out[gripping == 1] += config.gripper_scale * np.log(closed)[None, :]
        out[gripping == 0] += config.gripper_scale * np.log(1.0 - closed)[None, :]
    if reach is not None and model.reach is not None:
        reach = np.asarray(reach)
        inside = np.clip(model.reach[actions], REACH_FLOOR, 1.0 - REACH_FLOOR)
        out[reach == 1] += config.reach_scale * np.log(inside)[None, :]
        out[reach == 0] += config.reach_scale * np.log(1.0 - inside)[None, :]
    if not seen.any():
        return out
    eps = 1e-6

    def scaled(head):
        q = np.nan_to_num(probs[head][seen], nan=1.0 / probs[head].shape[1])
        prior = np.maximum(model.priors[head], PRIOR_FLOOR)  # a class rare in training is not a sure thing
        return (q + eps) / prior[None, :] ** config.prior_power

    log_e = np.log(scaled("onion") @ model.onion.T) + np.log(scaled("eef") @ model.eef.T)
    log_e += np.log(scaled("action")[:, actions])
    out[seen] += config.emission_scale * log_e
    has = np.array([s.prediction != Prediction.Unknown for s, _ in DECISIONS])
    pred = np.array([s.prediction for s, _ in DECISIONS])
    c = config.verdict_accuracy
    for t in np.flatnonzero(seen & (predictions > 0)):
        match = pred == predictions[t]
        out[t] += np.where(has, np.log(np.where(match, c, 1 - c) / 0.5), 0.0)
    return out


def decode(probs: dict[str, np.ndarray], seen: np.ndarray, predictions: np.ndarray, model: StepModel,
           config: DecoderConfig = DecoderConfig(), gripping: np.ndarray | None = None,
           reach: np.ndarray | None = None) -> list[Decision]:
    """The most likely decisions (Viterbi) of one agent over T frames.

    probs: SA-Net head -> [T, classes] posteriors (NaN rows where no camera frame);
    seen: [T] whether the frame carries evidence; predictions: [T] the detector's
    verdict on the onion in focus (a `Prediction`, 0 when none); gripping: [T] the
    agent's gripper (1 closed, 0 open, -1 not known), or None; reach: [T] whether an
    onion is in the agent's reach (1 yes, 0 no, -1 not known), or None."""
    T, K = len(seen), len(DECISIONS)
    if T == 0:
        return []
    evidence = frame_log_evidence(probs, np.asarray(seen, bool), np.asarray(predictions), model, config, gripping,
                                  reach)
    successors = _successors(model, config)
    # Expanded states: decision k at chain position j (0 .. m-1); j = m-1 is the free one.
    # A decision of chain length L[k] enters at position m - L[k] and must pass through
    # the L[k] - 1 positions after it before it may end.
    L = model.chain_lengths(config)
    m = int(L.max())
    actions = np.array([a for _, a in DECISIONS])
    remaining = np.maximum(model.duration[actions] - (L - 1), 1.0)
    p_end = np.clip(1.0 / remaining, 1e-3, 0.999)
    log_stay, log_end = np.log1p(-p_end), np.log(p_end)
    log_next = np.full((K, K), -np.inf)  # [from, to] log P(next decision | decision ends)
    for k, nxt in enumerate(successors):
        for j, p in nxt:
            log_next[k, j] = np.log(p)
    n = K * m
    start, free = np.arange(K) * m + (m - L), np.arange(K) * m + m - 1
    single = L == 1  # entering is being at the free position: a restart and a stay are one state
    delta = np.full(n, -np.inf)
    delta[start] = -np.log(K) + evidence[0]  # the entry position of every decision
    back = np.zeros((T, n), np.int64)
    for t in range(1, T):
        new = np.full(n, -np.inf)
        arg = np.zeros(n, np.int64)
        view = delta.reshape(K, m)
        for j in range(1, m):  # advance along the chain
            new[j::m] = view[:, j - 1]
            arg[j::m] = np.arange(K) * m + j - 1
        stay = view[:, m - 1] + log_stay  # stay at the free position
        better = stay > new[free]
        new[free] = np.where(better, stay, new[free])
        arg[free] = np.where(better, free, arg[free])
        # end a decision (from its free position) and start the next one at its entry position
        cand = (view[:, m - 1] + log_end)[:, None] + log_next
        best, best_src = cand.max(axis=0), cand.argmax(axis=0)
        take = np.where(single, best > new[start], True)
        new[start] = np.where(take, best, new[start])
        arg[start] = np.where(take, free[best_src], arg[start])
        delta = new + np.repeat(evidence[t], m)
        back[t] = arg
    # backtrack
    path = np.zeros(T, np.int64)
    path[-1] = int(np.argmax(delta))
    for t in range(T - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    decisions, first = [], 0
    for t in range(1, T + 1):
        if t == T or _starts(path, t, m, L):
            s, a = DECISIONS[path[t - 1] // m]
            decisions.append(Decision(first, t - 1, s, a))
            first = t
    return decisions


def split_waits(decisions: list[Decision], waits: list[tuple[int, int]],
                actions=grammar.cut_short) -> list[Decision]:
    """Each decision of `actions` (those the robot cuts short when it yields to the
    human, `protocol.robot_yields`) with a wait inside, (first, last) frames where its
    hand is held still in mid-air (`rules.held_still`), becomes the action up
    to the wait, a Noop in the same state through it, and the action again after it:
    the robot that yields stops where its hand is and decides again, and the network,
    which saw few such waits in training, reads the still arm as the action going on."""
    out = []
    for d in decisions:
        pieces = [d]
        if d.action in actions:
            pieces, start = [], d.first
            for w0, w1 in waits:
                w0, w1 = max(w0, start), min(w1, d.last)
                if w0 > w1:
                    continue
                if w0 > start:
                    pieces.append(Decision(start, w0 - 1, d.state, d.action))
                pieces.append(Decision(w0, w1, d.state, int(Action.Noop), yielded=True))
                start = w1 + 1
            if start <= d.last:
                pieces.append(Decision(start, d.last, d.state, d.action))
        out.extend(pieces)
    return out


def split_front_waits(decisions: list[Decision], model: StepModel, config: DecoderConfig) -> list[Decision]:
    """Each Inspect followed by a PlaceOnConveyor that lasts over `front_wait_share` of
    the Inspect's mean duration (`model.duration`) becomes an Inspect of that mean and a
    Noop through the rest, in the state the PlaceOnConveyor starts from: the robot
    inspected, then waited in front holding the onion for the human to clear the belt
    (placing on it contends, `protocol.contends`, and the human has priority), and the
    network reads the arm held still in front as the inspection going on. The
    inspection takes the robot a fixed time, so the excess is the wait."""
    typical = max(1, int(round(model.duration[Action.Inspect])))
    longest = int(np.ceil(config.front_wait_share * model.duration[Action.Inspect]))
    out = []
    for d, nxt in zip(decisions, [*decisions[1:], None]):
        if (d.action == Action.Inspect and nxt is not None and nxt.action == Action.PlaceOnConveyor
                and d.last - d.first + 1 > longest):
            out.append(Decision(d.first, d.first + typical - 1, d.state, d.action))
            out.append(Decision(d.first + typical, d.last, nxt.state, int(Action.Noop), yielded=True))
        else:
            out.append(d)
    return out


def _starts(path: np.ndarray, t: int, m: int, L: np.ndarray) -> bool:
    """Whether frame t starts a new decision on the decoded path (its entry position;
    with a chain of one, where the decision changes: Noop after Noop is then one decision)."""
    k = path[t] // m
    if L[k] > 1:
        return path[t] % m == m - L[k]
    return path[t] != path[t - 1]
