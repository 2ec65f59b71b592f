"""What a trajectory dataset holds, on one screen (`hrcdata info DATASET`).

`describe_dataset` returns a JSON-serialisable summary: domain, agents, counts,
occlusion per agent, noise per state factor and for the action (the share of
visible steps whose observation differs from the ground truth, where that is known),
the observation model, and the provenance.
"""

from __future__ import annotations

import numpy as np

from hrcdata.datasets.observation_models import factor_values


def describe_dataset(dataset) -> dict:
    meta, steps = dataset.meta, dataset.steps
    agents = {}
    for agent in meta.agents:
        rows = steps[steps["agent"] == agent]
        absent = rows["absent"].to_numpy(bool) if "absent" in rows else np.zeros(len(rows), bool)
        rows = rows[~absent]  # an agent outside an open team has no step there: counted apart
        visible = rows[~rows["occluded"]]
        known = visible[visible["gt_state"].notna() & visible["gt_action"].notna() & (visible["obs_action"] >= 0)]
        entry = {"episodes": int(rows["episode"].nunique()), "steps": int(len(rows)),
                 "occluded_share": float(rows["occluded"].mean()) if len(rows) else 0.0,
                 "steps_with_ground_truth": int(rows["gt_state"].notna().sum()), "noise": None}
        if absent.any():
            entry["absent_steps"] = int(absent.sum())
        if len(known):
            true_s = known["gt_state"].to_numpy(np.int64)
            seen_s = known["obs_state"].to_numpy(np.int64)
            noise = {}
            for factor, t, o in zip(meta.state_factors, factor_values(true_s, meta.factor_sizes),
                                    factor_values(seen_s, meta.factor_sizes)):
                noise[factor.name] = float(np.mean(t != o))
            noise["action"] = float(np.mean(known["gt_action"].to_numpy(np.int64) != known["obs_action"].to_numpy()))
            noise["state"] = float(np.mean(true_s != seen_s))
            entry["noise"] = noise
        model = dataset.observation_model_for(agent)
        entry["observation_model"] = None if model is None else {
            "mean_correct": float(np.mean(np.diag(model))),
            "shape": list(model.shape)}
        agents[agent] = entry
    provenance = dict(meta.provenance)
    sources = provenance.get("recordings") or []
    return {"domain": meta.domain, "agents": agents, "states": meta.n_states, "actions": meta.n_actions,
            "state_factors": {f.name: list(f.values) for f in meta.state_factors},
            "action_names": list(meta.action_names), "counts": dataset.counts(),
            "observation_model_shared": dataset.shared_observation_model,
            "provenance": {k: v for k, v in provenance.items() if k != "recordings"},
            "recordings": len(sources)}


def format_description(doc: dict, path: str) -> str:
    lines = [f"{path}: domain {doc['domain']}, {doc['states']} states x {doc['actions']} actions, "
             f"{doc['counts']['episodes']} episodes, {doc['counts']['steps']} steps"]
    lines.append("  state factors: " + "; ".join(f"{k} {{{', '.join(v)}}}" for k, v in doc["state_factors"].items()))
    lines.append(f"  actions: {', '.join(doc['action_names'])}")
    for agent, a in doc["agents"].items():
        line = (f"  {agent}: {a['episodes']} episodes, {a['steps']} steps, {a['occluded_share']:.1%} occluded, "
                f"{a['steps_with_ground_truth']} with ground truth")
        if a["noise"]:
            line += "; seen wrong: " + ", ".join(f"{k} {v:.1%}" for k, v in a["noise"].items())
        model = a["observation_model"]
        line += ("; observation model: none (exact observations)" if model is None else
                 f"; observation model [{model['shape'][0]}x{model['shape'][1]}], mean P(seen right) "
                 f"{model['mean_correct']:.3f}")
        lines.append(line)
    prov = doc["provenance"]
    shown = {k: prov[k] for k in ("generator", "package_version", "seed", "pipeline", "labeler", "degraded") if k in prov}
    if doc["recordings"]:
        shown["recordings"] = doc["recordings"]
    lines.append("  provenance: " + (", ".join(f"{k} {v}" for k, v in shown.items()) if shown else "none recorded"))
    return "\n".join(lines)
