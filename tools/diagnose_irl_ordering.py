"""Why the thesis's ordering ILE(MMAP-BIRL) ≤ ILE(HiddenDataEM) < ILE(MAP-BIRL) does not
reproduce with exact learners (issue 3): the measurements behind BENCHMARKS.md.

    .venv/bin/python tools/diagnose_irl_ordering.py --batches 10 --jobs 2

Settings, each at 30 % noise with random occlusion 10–40 %, the thesis's sizes and the
paired batches of ``hrcdata experiment occlusion`` (same datasets, same metrics):
``forest`` (the domain's weights, the thesis's code: [−0.5, −1, 1]), ``forest-text`` (the
weights the thesis's text gives: [−0.5, −1, 0.1]) and ``sorting``.

Per (setting, occlusion, learner), over the batches:
- ILE (optimal policy of the learned reward, as ``irl.metrics``) and ILE / Σ_s |V*(s)|;
- "wrong states": states where the learned reward's optimal action is not optimal for
  the true reward, and the largest true Q* gap over them (how near-tied they are);
- the mean learned weights, and how many of them have the sign of the true weight
  (what the thesis calls "maintaining the general trend of the rewards");
- in how many batches the ordering holds, and MMAP ≤ HDEM and HDEM < MAP separately
  (ties within 1e-9 count for ≤, not for <).

Forest, the goal-weight sweep: the ILE of the rewards [w_river, w_army, g] with the
river and army weights fixed at MMAP-BIRL's mean (30 % occlusion) and g from 2.5 to 4.0,
which locates, at those penalties, the goal weight below which the near-tied states
flip back to the expert's action (per batch the penalties move it).

Sorting, data level: at every decision state where the sorter holds an inspected onion,
the share of the steps OBSERVED there whose action is optimal in the observed state.
That is the evidence MAP-BIRL takes as true; with symmetric noise p it is 1 − p in
expectation at every such state, so below p = 0.5 the majority of what MAP-BIRL sees
is still the expert's decision.

Forest with a Boltzmann demonstrator (with setting ``forest``; ``--no-boltzmann`` skips it): the expert samples
softmax(β·Q_soft) of the true weights at the learners' β = 0.3, the model BIRL assumes,
and the ILE compares each learner's own Boltzmann policy with that expert policy (0 at
the true weights, so it no longer favours large weights).

Two ablations test the mechanisms named in BENCHMARKS.md (each with its domain's setting):
- sorting, MAP-BIRL at noise 0.3–0.48 (20 % occlusion): in how many batches its
  reward's optimal policy leaves the expert's, and the smallest margin by which the
  right placement's weight beats the wrong one's;
- forest (30 % noise, 30 % occlusion), HiddenDataEM with m fully occluded steps
  appended to every trajectory: the evidence is the same, only the finite horizon of
  its maximum-entropy model moves away from the observed steps.

Prints a table and, last, one JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict

import numpy as np

from hrcdata.datasets.trajectories import TrajectoryDataset
from hrcdata.irl import experiments, planning
from hrcdata.irl.demos import expert_policy, synthesize_dataset
from hrcdata.irl.domains import forest, get_domain
from hrcdata.irl.domains import sorting_single as sorting
from hrcdata.irl.learners import make_learner
from hrcdata.irl.metrics import evaluate, optimal_policy

SETTINGS = {"forest": ("forest", None), "forest-text": ("forest", (-0.5, -1.0, 0.1)), "sorting": ("sorting", None)}
NOISE = 0.3
TIE = 1e-9


def wrong_states(mdp, weights: np.ndarray, q_true: np.ndarray) -> tuple[int, float]:
    """(number of states whose learned optimal action is not optimal for the true reward,
    the largest true Q* gap at them)."""
    chosen = optimal_policy(mdp, weights).argmax(axis=1)
    best = q_true.max(axis=1)
    gap = best - q_true[np.arange(mdp.n_states), chosen]
    wrong = gap > TIE * (1.0 + np.abs(best))
    return int(wrong.sum()), float(gap[wrong].max()) if wrong.any() else 0.0


GOAL_SWEEP = (2.5, 2.75, 3.0, 3.25, 3.5, 3.75, 4.0)


def goal_weight_sweep(mdp, penalties: np.ndarray) -> list[list[float]]:
    """[[g, ILE of [penalties..., g]], ...]: forest's last feature is the goal."""
    return [[g, round(evaluate(mdp, np.append(penalties, g))["ile"], 4)] for g in GOAL_SWEEP]


def boltzmann_expert_forest(batches: int, seed: int, beta: float = 0.3) -> dict:
    """Forest, 30 % noise, random occlusion, demonstrator softmax(β·Q_soft(θ_true)):
    Σ_s |V^πE − V^πL| with πL each learner's Boltzmann policy, over paired batches."""
    dom = get_domain("forest")
    mdp = dom.mdp
    reward = mdp.reward(mdp.true_weights)
    v_expert = planning.policy_value(mdp, expert_policy(mdp, mdp.true_weights, beta), reward)
    n, length = experiments.SIZES["forest"]
    out = {}
    for occ in experiments.OCCLUSIONS:
        ile = np.array([[np.abs(v_expert - planning.policy_value(
            mdp, make_learner(m, seed=seed + 10_000 * b).fit(ds, mdp).policy_, reward)).sum()
            for m in experiments.METHODS]
            for b in range(batches)
            for ds in [synthesize_dataset(dom, n, length, occlusion=occ, noise=NOISE, seed=seed + 10_000 * b,
                                          expert_beta=beta)]])
        m_le_h, h_lt_p = ile[:, 0] <= ile[:, 1] + TIE, ile[:, 1] < ile[:, 2] - TIE
        out[f"{occ:.1f}"] = {
            "ile": dict(zip(experiments.METHODS, np.round(ile.mean(axis=0), 2).tolist())),
            "ile_std": dict(zip(experiments.METHODS, np.round(ile.std(axis=0, ddof=1), 2).tolist())),
            "batches_mmap_le_hdem": int(m_le_h.sum()), "batches_hdem_lt_map": int(h_lt_p.sum()),
            "batches_ordering": int((m_le_h & h_lt_p).sum())}
        print(f"forest, Boltzmann expert, occlusion {occ:.1f}: {out[f'{occ:.1f}']}", file=sys.stderr, flush=True)
    return out


MAP_NOISES = (0.3, 0.4, 0.45, 0.48)
APPENDED = (0, 1, 5, 20)


def map_birl_noise_sweep(batches: int, seed: int) -> dict:
    """Sorting, MAP-BIRL, 20 % occlusion: policy flips and weight margins per noise level."""
    n, length = experiments.SIZES["sorting"]
    out = {}
    for noise in MAP_NOISES:
        iles, weights = [], []
        for b in range(batches):
            ds = synthesize_dataset("sorting", n, length, occlusion=0.2, noise=noise, seed=seed + 10_000 * b)
            model = make_learner("map-birl", seed=seed + 10_000 * b).fit(ds)
            iles.append(evaluate(model.mdp_, model.weights_)["ile"])
            weights.append(model.weights_)
        w = np.array(weights)  # features: good/bad on conveyor, good/bad in bin, claim, pick
        out[f"{noise:.2f}"] = {"batches_policy_not_expert": int(sum(i > TIE for i in iles)),
                               "max_ile": round(float(max(iles)), 3),
                               "min_margin_good": round(float((w[:, 0] - w[:, 2]).min()), 3),
                               "min_margin_bad": round(float((w[:, 3] - w[:, 1]).min()), 3)}
        print(f"sorting MAP-BIRL, noise {noise:.2f}: {out[f'{noise:.2f}']}", file=sys.stderr, flush=True)
    return out


def with_hidden_tail(ds, m: int):
    """The dataset with m occluded steps (state and action unknown) after every trajectory."""
    tail = np.full(m, -1, dtype=np.int64)
    episodes = [{key: np.concatenate([getattr(t, key), tail]) for key in ("obs_state", "obs_action", "gt_state", "gt_action")}
                for t in ds.trajectories()]
    return TrajectoryDataset.from_arrays(ds.meta, episodes, agent="expert", observation_model=ds.observation_model)


def hdem_horizon_ablation(batches: int, seed: int) -> dict:
    """Forest, 30 % noise, 30 % occlusion: mean learned weights of HiddenDataEM with m
    hidden steps appended, against MMAP-BIRL's (whose stationary model does not change)."""
    dom = get_domain("forest")
    n, length = experiments.SIZES["forest"]
    datasets = [synthesize_dataset(dom, n, length, occlusion=0.3, noise=NOISE, seed=seed + 10_000 * b)
                for b in range(batches)]
    out = {"mmap-birl": np.round(np.mean([make_learner("mmap-birl", seed=seed + 10_000 * b).fit(ds).weights_
                                          for b, ds in enumerate(datasets)], axis=0), 2).tolist()}
    for m in APPENDED:
        out[f"hidden-data-em+{m}"] = np.round(np.mean(
            [make_learner("hidden-data-em", seed=seed + 10_000 * b).fit(with_hidden_tail(ds, m), dom.mdp).weights_
             for b, ds in enumerate(datasets)], axis=0), 2).tolist()
    print(f"forest HiddenDataEM with m hidden steps appended (mean weights): {out}", file=sys.stderr, flush=True)
    return out


def observed_decision_agreement(batches: int, seed: int) -> dict:
    """Sorting: share of observed steps at held, inspected decision states whose action is
    optimal in the OBSERVED state, per observed state, pooled over the batches (no occlusion)."""
    dom = get_domain("sorting")
    q_true = planning.optimal_q(dom.mdp, dom.mdp.true_weights)
    optimal = q_true >= q_true.max(axis=1, keepdims=True) - TIE
    n, length = experiments.SIZES["sorting"]
    decision = [sorting.index(o, e, p) for (o, e) in ((sorting.PICKED, sorting.AT_HOME),
                                                      (sorting.IN_FRONT, sorting.IN_FRONT))
                for p in (sorting.BAD, sorting.GOOD)]
    hits, seen = defaultdict(int), defaultdict(int)
    for b in range(batches):
        ds = synthesize_dataset("sorting", n, length, occlusion=0.0, noise=NOISE, seed=seed + 10_000 * b)
        for traj in ds.trajectories():
            for s, a in zip(traj.obs_state, traj.obs_action):
                if s in decision:
                    seen[int(s)] += 1
                    hits[int(s)] += bool(optimal[s, a])
    return {dom.mdp.state_names[s]: {"steps": seen[s], "optimal_share": round(hits[s] / seen[s], 4)}
            for s in decision if seen[s]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batches", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--settings", default=",".join(SETTINGS))
    ap.add_argument("--no-boltzmann", action="store_true", help="skip the Boltzmann-demonstrator forest run")
    args = ap.parse_args(argv)

    result = {"benchmark": "irl_ordering", "noise": NOISE, "batches": args.batches, "settings": {}}
    for name in args.settings.split(","):
        domain_name, weights = SETTINGS[name]
        exp = experiments.OcclusionExperiment(domain_name, batches=args.batches, seed=args.seed,
                                              occlusion_noises=(NOISE,), noise_panel=False, true_weights=weights)
        rows = experiments.run(exp, jobs=args.jobs, progress=False)
        dom = get_domain(domain_name)
        if weights is not None:
            dom = dom.with_true_weights(weights)
        q_true = planning.optimal_q(dom.mdp, dom.mdp.true_weights)
        v_scale = float(np.abs(q_true.max(axis=1)).sum())
        by = defaultdict(dict)  # (occlusion, batch) -> method -> row
        for r in rows:
            w = np.array([float(x) for x in r["weights"].split()])
            r["wrong_states"], r["wrong_max_gap"] = wrong_states(dom.mdp, w, q_true)
            r["w"] = w
            by[(r["occlusion"], r["batch"])][r["method"]] = r
        table = {}
        for occ in sorted({k[0] for k in by}):
            cells = [by[k] for k in sorted(by) if k[0] == occ]
            entry = {}
            for method in experiments.METHODS:
                rs = [c[method] for c in cells]
                entry[method] = {
                    "ile": round(float(np.mean([r["ile"] for r in rs])), 4),
                    "ile_relative": float(f"{np.mean([r['ile'] for r in rs]) / v_scale:.3g}"),
                    "wrong_states": round(float(np.mean([r["wrong_states"] for r in rs])), 2),
                    "wrong_max_gap": round(float(max(r["wrong_max_gap"] for r in rs)), 4),
                    "weights": np.round(np.mean([r["w"] for r in rs], axis=0), 2).tolist(),
                    "signs_right": round(float(np.mean([(np.sign(r["w"]) == np.sign(dom.mdp.true_weights)).sum()
                                                        for r in rs])), 2),
                }
            ile = np.array([[c[m]["ile"] for m in experiments.METHODS] for c in cells])
            m_le_h = ile[:, 0] <= ile[:, 1] + TIE
            h_lt_p = ile[:, 1] < ile[:, 2] - TIE
            entry["batches_ordering"] = int((m_le_h & h_lt_p).sum())
            entry["batches_mmap_le_hdem"] = int(m_le_h.sum())
            entry["batches_hdem_lt_map"] = int(h_lt_p.sum())
            table[f"{occ:.1f}"] = entry
            print(f"{name:12s} occlusion {occ:.1f}: ordering {entry['batches_ordering']}/{len(cells)} "
                  f"(M<=H {entry['batches_mmap_le_hdem']}, H<P {entry['batches_hdem_lt_map']})  " +
                  "  ".join(f"{m}: ILE {e['ile']:.3f} ({e['ile_relative']:.1e} of sum V*), "
                            f"{e['wrong_states']:.1f} wrong states, max gap {e['wrong_max_gap']:.3f}, "
                            f"w {e['weights']} ({e['signs_right']:.1f} signs right)" for m, e in ((m, entry[m]) for m in experiments.METHODS)),
                  file=sys.stderr, flush=True)
        result["settings"][name] = {"true_weights": dom.mdp.true_weights.tolist(), "sum_abs_v_star": round(v_scale, 3),
                                    "occlusion": table}
        if domain_name == "forest":
            n, length = exp.sizes
            shares = [np.mean(np.concatenate([t.gt_state for t in synthesize_dataset(
                dom, n, length, seed=args.seed + 10_000 * b).trajectories()]) == forest.GOAL) for b in range(args.batches)]
            result["settings"][name]["expert_share_at_goal"] = round(float(np.mean(shares)), 3)
            penalties = np.array(table["0.3"]["mmap-birl"]["weights"][:-1])
            sweep = goal_weight_sweep(dom.mdp, penalties)
            result["settings"][name]["goal_weight_sweep"] = {"penalties": penalties.tolist(), "ile": sweep}
            print(f"{name:12s} goal-weight sweep at penalties {penalties.tolist()}: {sweep}", file=sys.stderr)
    settings = args.settings.split(",")
    if "sorting" in settings:
        result["sorting_observed_decisions"] = observed_decision_agreement(args.batches, args.seed)
        print(f"sorting, observed decisions: {result['sorting_observed_decisions']}", file=sys.stderr)
        result["sorting_map_birl_noise_sweep"] = map_birl_noise_sweep(args.batches, args.seed)
    if "forest" in settings:
        result["forest_hdem_hidden_tail"] = hdem_horizon_ablation(args.batches, args.seed)
        if not args.no_boltzmann:
            result["forest_boltzmann_expert"] = boltzmann_expert_forest(args.batches, args.seed)
    print(json.dumps(result, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
