"""The demo's report: the sentence that opens it, its table, its PNG plots.

`headline(report)` says in one sentence what was learned and, where a figure falls
short of its target (`TARGETS`), says so; `summary_table(report)` is what the demo
prints and writes to report.md, the headline first; `write_plots` draws labelling
accuracy, learned against true reward weights and the observation models.
"""

from __future__ import annotations

AGENT = "human"   # whose trajectories the tabular learners learn from (thesis 5.4.2)
# Below about this many of the human's steps MMAP-BIRL's prior outweighs the data, on the
# cell's truth as on expert data (BENCHMARKS.md, "How many steps MMAP-BIRL needs").
PRIOR_REGIME_STEPS = 90
# The default demo's targets (issue 29): the human's extracted steps, MMAP-BIRL's LBA on
# them, its ILE against the prior-only fit's, the occlusion flag against the truth,
# wall time and size of the demo folder.
TARGETS = {"human_steps": 120, "mmap_lba": 0.9, "ile_share_of_prior": 0.5, "occlusion_precision": 0.9,
           "occlusion_recall": 0.9, "minutes": 8.0, "mib": 300.0}


def labelling_figures(dataset) -> dict:
    """Per agent: steps, occluded share, and the share of visible steps seen right per
    state factor, for the whole state and for the action."""
    from hrcdata.datasets.info import describe_dataset

    doc = describe_dataset(dataset)
    agents = {}
    for agent, a in doc["agents"].items():
        accuracy = {k: 1.0 - v for k, v in (a["noise"] or {}).items()}
        agents[agent] = {"steps": a["steps"], "occluded_share": a["occluded_share"], "accuracy": accuracy,
                         "observation_model_error_rates":
                             doc["provenance"].get("observation_model", {}).get(agent, {}).get("error_rates")}
    return {"agents": agents}


def shortfalls(report: dict) -> list[str]:
    """Each target of TARGETS the report's figures miss, as a phrase."""
    t, out = TARGETS, []
    steps = report["dataset"]["agents"].get(AGENT, {}).get("steps", 0)
    if steps < t["human_steps"]:
        out.append(f"the {AGENT} has {steps} extracted steps (target {t['human_steps']})")
    mmap = report["models"].get("mmap-birl")
    prior = report.get("prior_only", {}).get("ile")
    if mmap is not None:
        if mmap["lba"] < t["mmap_lba"]:
            out.append(f"MMAP-BIRL's LBA is {mmap['lba']:.2f} (target {t['mmap_lba']})")
        if prior is not None and mmap["ile"] > t["ile_share_of_prior"] * prior:
            out.append(f"its ILE {mmap['ile']:.1f} is over half the prior-only fit's {prior:.1f}")
    occ = report.get("occlusion")
    if occ:
        for key in ("precision", "recall"):
            value = occ.get(key)
            if value is not None and value < t[f"occlusion_{key}"]:
                out.append(f"the occlusion flag's {key} is {value:.2f} (target {t[f'occlusion_{key}']})")
        if not occ.get("true_occluded"):
            out.append("no step was occluded")
    minutes = report.get("wall_s", 0.0) / 60.0
    if minutes > t["minutes"]:
        out.append(f"it took {minutes:.1f} min (target {t['minutes']:g})")
    mib = report.get("size_mib")
    if mib is not None and mib > t["mib"]:
        out.append(f"it wrote {mib:.0f} MiB (target {t['mib']:g})")
    return out


def headline(report: dict) -> str:
    """One sentence: what was learned from the pixels, and what fell short."""
    mmap, ref = report["models"].get("mmap-birl"), report["models"].get("map-birl")
    prior = report.get("prior_only", {}).get("ile")
    steps = report["dataset"]["agents"].get(AGENT, {}).get("steps", 0)
    if mmap is None:
        said = f"From {steps} of the {AGENT}'s steps extracted from the recordings' pixels, nothing was trained"
    else:
        learned = mmap["lba"] >= TARGETS["mmap_lba"] and (prior is None or mmap["ile"] <= 0.5 * prior)
        said = (f"From {steps} of the {AGENT}'s steps extracted from the recordings' pixels, MMAP-BIRL "
                f"{'recovered a reward under which the ' + AGENT + ' acts as the expert in' if learned else 'learned a reward that matches the expert in only'} "
                f"{mmap['lba']:.0%} of the states (LBA; ILE {mmap['ile']:.1f}"
                + (f" against {prior:.1f} for the prior alone" if prior is not None else "") + ")"
                + (f", MAP-BIRL on the same steps {ref['lba']:.0%} (ILE {ref['ile']:.1f})" if ref else ""))
    team = report.get("team_models", {}).get("dec-airl")
    if team and "lba" in team:
        said += (f"; Dec-AIRL on both agents' steps acts as the expert team in {team['lba']['robot']:.0%} (robot) "
                 f"and {team['lba']['human']:.0%} ({AGENT}) of the states")
    short = shortfalls(report)
    return said + (". Short of its targets: " + "; ".join(short) + "." if short else ", every target met.")


def summary_table(report: dict) -> str:
    """The report as Markdown: the headline, then a table (what the demo prints)."""
    lines = [headline(report), "", "| stage | figure | value |", "| --- | --- | --- |"]
    det = report["detection"]
    for label, ap in det["ap50"].items():
        lines.append(f"| detection ({det['detector']}) | AP@0.5 {label} | {ap:.3f} |")
    lines.append(f"| detection | blemish accuracy | {det['blemish_accuracy']:.3f} |")
    for agent, entry in report["dataset"]["agents"].items():
        lines.append(f"| labelling | {agent}: steps / occluded | {entry['steps']} / {entry['occluded_share']:.1%} |")
        for k, v in entry["accuracy"].items():
            lines.append(f"| labelling | {agent}: {k} seen right | {v:.1%} |")
    for agent, r in report.get("decision_recall", {}).items():
        lines.append(f"| labelling | {agent}: extracted steps per true decision | {r:.2f} |")
    occ = report.get("occlusion")
    if occ:
        p, r = occ.get("precision"), occ.get("recall")
        lines.append(f"| occlusion | flag against the visibility truth: precision / recall | "
                     f"{'-' if p is None else f'{p:.3f}'} / {'-' if r is None else f'{r:.3f}'} "
                     f"({occ.get('true_occluded', 0)} truly occluded steps) |")
    for name, m in report["models"].items():
        lines.append(f"| IRL ({AGENT}) | {name}: ILE / LBA | {m['ile']:.3f} / {m['lba']:.3f} |")
        pairs = ", ".join(f"{n} {w:+.2f}" for n, w in zip(m["feature_names"], m["weights"]))
        lines.append(f"| IRL ({AGENT}) | {name}: learned weights | {pairs} |")
    prior = report.get("prior_only")
    if prior:
        lines.append(f"| IRL ({AGENT}) | the prior alone (every weight {prior['weight']:+.2f}): ILE / LBA | "
                     f"{prior['ile']:.3f} / {prior['lba']:.3f} |")
    first = next(iter(report["models"].values()), None)
    if first is not None and first.get("true_weights") is not None:
        pairs = ", ".join(f"{n} {w:+.2f}" for n, w in zip(first["feature_names"], first["true_weights"]))
        lines.append(f"| IRL ({AGENT}) | true weights | {pairs} |")
    for name, m in report.get("team_models", {}).items():
        if "lba" not in m:
            lines.append(f"| IRL (team) | {name} | not trained: {m.get('error')} |")
            continue
        lines.append(f"| IRL (team) | {name}: LBA robot / human | {m['lba']['robot']:.3f} / {m['lba']['human']:.3f} "
                     f"({m['iterations']} iterations) |")
    shares = stage_shares(report)
    if shares:
        lines.append("| run | wall time, share per stage | "
                     + ", ".join(f"{k} {v:.0%}" for k, v in shares.items()) + f" of {report['wall_s'] / 60:.1f} min |")
    if report.get("size_mib") is not None:
        lines.append(f"| run | demo folder | {report['size_mib']:.0f} MiB |")
    lines.append("")
    lines.append("ILE = Σ_s |V*(s) − V^πL(s)|, the value lost under the true reward by acting optimally for the "
                 "learned one (lower is better); LBA = share of states where that policy acts optimally.")
    steps = report["dataset"]["agents"].get(AGENT, {}).get("steps", 0)
    if steps < PRIOR_REGIME_STEPS:
        lines.append(f"The {AGENT}'s extracted trajectories hold {steps} steps; below about {PRIOR_REGIME_STEPS} "
                     "true steps MMAP-BIRL's prior outweighs the data even on the ground truth (BENCHMARKS.md, "
                     "\"How many steps MMAP-BIRL needs\"): record longer or more episodes (--seconds, --episodes) "
                     "for a learned reward.")
    return "\n".join(lines)


def stage_shares(report: dict) -> dict[str, float]:
    """Each stage's share of the demo's wall time: the record-and-extract stage split
    between recording and extraction in proportion to the workers' seconds in each."""
    seconds, wall = dict(report.get("seconds", {})), report.get("wall_s")
    if not wall:
        return {}
    workers = report.get("worker_seconds", {})
    both = seconds.pop("record+extract", None)
    total = sum(workers.values())
    if both is not None and total > 0:
        seconds = {**{k: both * v / total for k, v in workers.items()}, **seconds}
    return {k: v / wall for k, v in seconds.items()}


def write_plots(folder, report: dict, dataset, estimates) -> list:
    """The PNG plots of the report (labelling accuracy, reward weights, observation models)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from hrcdata.datasets.observation_models import plot_confusions
    from hrcdata.fileio import atomic_output_file

    folder.mkdir(parents=True, exist_ok=True)
    written = []

    def save(fig, name: str) -> None:
        path = folder / name
        fig.tight_layout()
        with atomic_output_file(path, "wb") as f:
            fig.savefig(f, format="png", dpi=110)
        plt.close(fig)
        written.append(path)

    agents = report["dataset"]["agents"]
    keys = [k for k in next(iter(agents.values()))["accuracy"]]
    fig, ax = plt.subplots(figsize=(7, 3.4))
    width = 0.8 / max(len(agents), 1)
    for i, (agent, entry) in enumerate(agents.items()):
        ax.bar(np.arange(len(keys)) + i * width, [entry["accuracy"].get(k, np.nan) for k in keys], width,
               label=f"{agent} ({entry['occluded_share']:.0%} occluded)")
    ax.set_xticks(np.arange(len(keys)) + width * (len(agents) - 1) / 2, keys)
    ax.set(ylim=(0, 1.05), ylabel="share of visible steps seen right", title="labelling accuracy (extracted vs truth)")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=len(agents))  # below: not over bars near 1
    save(fig, "labelling_accuracy.png")

    models = report["models"]
    first = next(iter(models.values()))
    names, true = first["feature_names"], first["true_weights"]
    fig, ax = plt.subplots(figsize=(8, 3.6))
    series = ([("true", true)] if true is not None else []) + [(k, v["weights"]) for k, v in models.items()]
    width = 0.8 / len(series)
    for i, (label, w) in enumerate(series):
        w = np.asarray(w, float)
        ax.bar(np.arange(len(names)) + i * width, w / max(np.abs(w).max(), 1e-12), width, label=label)
    ax.set_xticks(np.arange(len(names)) + width * (len(series) - 1) / 2, names, rotation=25, ha="right", fontsize=8)
    ax.axhline(0, color="black", lw=0.5)
    ax.set(ylabel="weight / max |weight|", title=f"reward weights of the {AGENT}: true vs learned")
    ax.legend(fontsize=8)
    save(fig, "reward_weights.png")

    value_names = {f.name: f.values for f in dataset.meta.state_factors} | {"action": dataset.meta.action_names}
    for agent, est in estimates.items():
        path = folder / f"observation_model_{agent}.png"
        plot_confusions(est, value_names, path, title=f"{agent}: P(seen | true) from {est.steps} extracted steps")
        written.append(path)
    return written
