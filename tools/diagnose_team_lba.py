"""Where a team model's LBA is lost (issue 29): the states it gets wrong and what the data shows there.

    .venv/bin/python tools/diagnose_team_lba.py DATASET MODEL_DIR [--truth TRUTH_DATASET]

The LBA (``hrcdata.irl.team_metrics``) counts the joint states of the expert team's
support (183 from the uniform start), so an agent's local state weighs as many joint
states as it meets of the other agent's: a robot LBA of 52/61 is 156 of 183 joint
states, lost in a few local states of weight 7 or 13. Per agent this prints those local
states (weight, wrong joint states, the expert's action, the learned one and its
probability) with what the learner was given there: the agent's own steps labelled in
that state (``steps``) and the joint pairs it trained on (``pairs``), action counts
each. Where the dataset keeps the truth of its steps (``gt_state``, ``gt_action``), the
true (state, action) of the steps labelled there (``truly``) and the steps truly there
(``truly here``) tell a label error from the learner's; ``--truth`` adds the action
counts of the ground-truth twin's steps in that state, which also shows the steps the
extraction never made. It also says how much of the LBA lies in states the data never
shows (there the learned action is the network's generalisation, not the data's) and
the LBA on the smaller support of the cell's own start (``start="home"``), which such
states are not part of.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter

import numpy as np

from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.errors import BadInputError
from hrcdata.irl import sorting_team_env as E
from hrcdata.irl import team_metrics
from hrcdata.irl.team_data import TeamDemonstrations
from hrcdata.irl.team_model import TeamPolicy
from hrcdata.tasks import sorting as S


def state_name(s: int) -> str:
    x = S.decode_state(int(s))
    return (f"{s} ({S.Onion(x.onion).name}, {S.Eef(x.eef).name}, {S.Prediction(x.prediction).name}, "
            f"{x.interaction})")


def tally(actions) -> str:
    """'Pick 3, Noop 1' (most frequent first); '-' for none."""
    counts = Counter(S.ACTIONS[int(a)] for a in actions)
    return ", ".join(f"{a} {n}" for a, n in counts.most_common()) or "-"


def agent_report(i: int, tables: np.ndarray, ds: TrajectoryDataset, demos: TeamDemonstrations,
                 truth: TrajectoryDataset | None) -> list[str]:
    """The lines for agent ``i`` (module docstring)."""
    agent = E.AGENTS[i]
    pairs, _ = team_metrics.evaluation_states()
    probs = team_metrics.rows(tables, pairs, i)
    wrong = probs.argmax(axis=1) != E.EXPERT[i, pairs[:, i]]
    steps = ds.steps[(ds.steps["agent"] == agent) & (ds.steps["obs_state"] >= 0)]
    has_truth = steps["gt_state"].notna().all() and len(steps)
    seen = set(steps["obs_state"])
    local, weight = np.unique(pairs[:, i], return_counts=True)
    unseen = [s for s in local if s not in seen]
    n = len(pairs)
    home = team_metrics.learned_behavior_accuracy(tables, start="home")[agent]["lba"]
    lines = [f"{agent}: LBA {1 - wrong.mean():.3f} = {n - wrong.sum()} of {n} joint states "
             f"({len(local)} local states, weight = joint states each stands for); {home:.3f} on the "
             f"{len(team_metrics.evaluation_states('home')[0])} joint states reachable from the cell's start (home)",
             f"  never in the data: {len(unseen)} local states ({', '.join(map(str, unseen))}), "
             f"{int(weight[np.isin(local, unseen)].sum())} of {n} joint states (the learned action there is the "
             f"network's generalisation)"]
    for s, w in zip(local, weight):
        here = pairs[:, i] == s
        k = int(wrong[here].sum())
        if not k:
            continue
        p = probs[here & wrong].mean(axis=0)
        lines.append(f"  {state_name(s)}: weight {w}, wrong {k}; expert {S.ACTIONS[E.EXPERT[i, s]]}, "
                     f"learned {S.ACTIONS[int(p.argmax())]} ({p.max():.2f})")
        labelled = steps[steps["obs_state"] == s]
        detail = f"steps {tally(labelled['obs_action'])}; pairs {tally(demos.actions[demos.states[:, i] == s, i])}"
        if has_truth:
            truly = Counter(f"{int(t)}/{S.ACTIONS[int(a)]}" for t, a in zip(labelled["gt_state"], labelled["gt_action"]))
            detail += (f"; truly {', '.join(f'{k} {v}' for k, v in truly.most_common()) or '-'}"
                       f"; truly here {tally(steps.loc[steps['gt_state'] == s, 'gt_action'])}")
        if truth is not None:
            t = truth.steps[(truth.steps["agent"] == agent) & (truth.steps["obs_state"] == s)]
            detail += f"; truth twin {tally(t['obs_action'])}"
        lines.append(f"      {detail}")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset")
    parser.add_argument("model_dir")
    parser.add_argument("--truth", help="the dataset's ground-truth twin (e.g. DEMO/dataset_groundtruth)")
    args = parser.parse_args(argv)
    try:
        ds = TrajectoryDataset.read(args.dataset)
        demos = TeamDemonstrations.from_dataset(ds, args.dataset)
        tables = TeamPolicy.load(args.model_dir).tables
        truth = TrajectoryDataset.read(args.truth) if args.truth else None
    except BadInputError as err:
        print(f"diagnose_team_lba: {err}", file=sys.stderr)
        return 1
    for i in range(len(E.AGENTS)):
        print("\n".join(agent_report(i, tables, ds, demos, truth)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
