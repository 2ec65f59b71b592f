"""Observation models P(o | s, a) of trajectory datasets: checks and simple builders.

A model is an [S·A, S·A] matrix: row = true (s, a), column = observed (s, a), rows sum
to 1; the (s, a) index is ``s * A + a`` (DESIGN.md, "Trajectory datasets").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from hrcdata.errors import BadInputError

def factor_values(index: np.ndarray, sizes) -> list[np.ndarray]:
    """Per-factor value arrays of flat state indices (mixed radix, first factor fastest)."""
    out, rest = [], np.asarray(index, dtype=np.int64).copy()
    for size in sizes:
        out.append(rest % size)
        rest = rest // size
    return out


# Rows of an observation model must sum to 1 within this tolerance.
_ROW_SUM_TOL = 1e-6


def validate_observation_model(model: np.ndarray, n_states: int, n_actions: int, where: str = "") -> np.ndarray:
    """Check shape [S·A, S·A], finite non-negative entries and rows summing to 1."""
    model = np.asarray(model, dtype=np.float64)
    n = n_states * n_actions
    at = f" in {where}" if where else ""
    if model.shape != (n, n):
        raise BadInputError(f"observation model{at} has shape {model.shape}, expected ({n}, {n}) = [S·A, S·A]")
    if not np.isfinite(model).all() or (model < 0).any():
        raise BadInputError(f"observation model{at} has negative or non-finite entries")
    bad = np.flatnonzero(np.abs(model.sum(axis=1) - 1.0) > _ROW_SUM_TOL)
    if bad.size:
        raise BadInputError(
            f"observation model{at}: {bad.size} rows do not sum to 1 (first: row {bad[0]}, "
            f"sum {model[bad[0]].sum():.6g}); rows are true (s, a), columns observed (s, a)"
        )
    return model


def state_noise_model(n_states: int, n_actions: int, confusions: dict[int, dict[int, float]]) -> np.ndarray:
    """Observation model that only confuses states: true (s, a) is seen as (s', a) with
    probability confusions[s][s'] (the rest of the mass stays on (s, a)); actions are seen as done."""
    S, A = n_states, n_actions
    O = np.eye(S * A)
    for s, row in confusions.items():
        for s_seen, p in row.items():
            for a in range(A):
                O[s * A + a, s * A + a] -= p
                O[s * A + a, s_seen * A + a] += p
    if (O < -1e-12).any():
        raise ValueError("confusion probabilities of a state exceed 1")
    return np.clip(O, 0.0, 1.0)


# ----------------------------------------------------------------------------- estimation
def factored_model(factor_sizes: Sequence[int], n_actions: int, confusions: Sequence[np.ndarray]) -> np.ndarray:
    """[S·A, S·A] model in which every state factor and the action are seen
    independently: P(o | s, a) = Π_f C_f[s_f, o_f] · C_a[a, o_a].

    `confusions`: one [n_f, n_f] row-stochastic matrix per state factor (in index
    order, the first varying fastest), then the action's [A, A]."""
    *state_parts, action_part = [np.asarray(c, dtype=np.float64) for c in confusions]
    if len(state_parts) != len(factor_sizes) or action_part.shape != (n_actions, n_actions):
        raise ValueError("one confusion matrix per state factor and one for the action are needed")
    state = np.ones((1, 1))
    for part, size in zip(state_parts, factor_sizes):
        if part.shape != (size, size):
            raise ValueError(f"a factor of {size} values needs a [{size}, {size}] confusion, got {part.shape}")
        state = np.kron(part, state)  # the first factor varies fastest
    return np.kron(state, action_part)


@dataclass(frozen=True)
class ObservationModelEstimate:
    """An empirical observation model and what it was estimated from.

    model: [S·A, S·A]; confusions: factor name ("action" last) -> [n, n] P(seen | true);
    error_rates: factor -> share of the steps on which it was seen wrong; steps: steps
    with ground truth and an observation; rows_from_data: rows (s, a) with at least
    their `alpha` observations of their own (the rest lean on the factored model)."""

    model: np.ndarray
    confusions: dict[str, np.ndarray]
    error_rates: dict[str, float]
    steps: int
    rows_from_data: int
    alpha: np.ndarray  # [S·A] the prior weight of each row


# Prior weights tried when `alpha` is chosen by cross-validation.
ALPHA_GRID = (1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1e3, 3e3, 1e4, 1e5)


def estimate_observation_model(factor_names: Sequence[str], factor_sizes: Sequence[int], n_actions: int,
                               true_state: np.ndarray, true_action: np.ndarray, seen_state: np.ndarray,
                               seen_action: np.ndarray, alpha: float | None = None,
                               seed: int = 0) -> ObservationModelEstimate:
    """P(o | s, a) from steps whose truth is known, by counts with smoothing that leans
    on a factored model where data is thin.

    1. Each state factor and the action get a confusion matrix from their own counts
       with Laplace smoothing (+1 per cell): dense data even for rare (s, a).
    2. Each row (s, a) of the full model is its own counts with a Dirichlet prior of
       weight `alpha` centred on the factored model: row = (N[s, a, ·] + α·F[s, a, ·]) /
       (N[s, a] + α). A well-observed (s, a) follows its data (joint errors included),
       an unseen one is the factored model. `alpha=None` chooses α from ALPHA_GRID:
       one for all rows by 5-fold cross-validated log-likelihood of held-out steps
       (folds drawn with `seed`), and, for a row whose own counts make another α at
       least 20 times more likely (Dirichlet-multinomial evidence, a strong Bayes
       factor), that one: a row with an error of its own (say a state always seen as
       another) then follows its data while the rest stay smooth.
    Steps hidden from view (-1) are occlusions, not noise: they are left out."""
    s, a = np.asarray(true_state, np.int64), np.asarray(true_action, np.int64)
    o_s, o_a = np.asarray(seen_state, np.int64), np.asarray(seen_action, np.int64)
    keep = (s >= 0) & (a >= 0) & (o_s >= 0) & (o_a >= 0)
    s, a, o_s, o_a = s[keep], a[keep], o_s[keep], o_a[keep]
    if len(s) == 0:
        raise BadInputError("no step has both its ground truth and an observation: nothing to estimate "
                            "an observation model from (record with ground truth, or carry a model over from "
                            "another dataset: `hrcdata obs-model DATASET --from OTHER_DATASET`)")
    if alpha is not None and not alpha > 0:
        raise BadInputError(f"alpha must be positive, got {alpha}")
    sizes = tuple(int(n) for n in factor_sizes)
    names = [*factor_names, "action"]
    confusions, prior = _factored_fit(sizes, n_actions, names, s, a, o_s, o_a)
    errors = {}
    for name, t, o in zip(names, [*factor_values(s, sizes), a], [*factor_values(o_s, sizes), o_a]):
        errors[name] = float(np.mean(t != o))
    counts, n = _row_counts(prior.shape[0], n_actions, s, a, o_s, o_a)
    if alpha is None:
        shared = _cross_validated_alpha(sizes, n_actions, s, a, o_s, o_a, seed)
        alphas = _evidence_alpha(counts, prior, shared)
    else:
        alphas = np.full(len(n), float(alpha))
    model = (counts + alphas[:, None] * prior) / (n + alphas[:, None])
    return ObservationModelEstimate(model, confusions, errors, int(len(s)), int((n[:, 0] >= alphas).sum()), alphas)


def _factored_fit(sizes, n_actions, names, s, a, o_s, o_a):
    confusions = {}
    for name, size, t, o in zip(names, [*sizes, n_actions], [*factor_values(s, sizes), a],
                                [*factor_values(o_s, sizes), o_a]):
        counts = np.ones((size, size))
        np.add.at(counts, (t, o), 1.0)
        confusions[name] = counts / counts.sum(axis=1, keepdims=True)
    return confusions, factored_model(sizes, n_actions, list(confusions.values()))


def _row_counts(n_rows, n_actions, s, a, o_s, o_a):
    counts = np.zeros((n_rows, n_rows))
    np.add.at(counts, (s * n_actions + a, o_s * n_actions + o_a), 1.0)
    return counts, counts.sum(axis=1, keepdims=True)


# A row leaves the shared α only for one that makes its counts this much more likely.
_BAYES_FACTOR = np.log(20.0)


def _evidence_alpha(counts: np.ndarray, prior: np.ndarray, shared: float) -> np.ndarray:
    """Per row, `shared`, or the α of ALPHA_GRID under which the row's counts are at
    least 20 times more likely (Dirichlet-multinomial likelihood of Dir(α·prior row))."""
    from scipy.special import gammaln

    n = counts.sum(axis=1)
    best = np.full(len(n), float(shared))
    rows = np.flatnonzero(n > 0)
    if len(rows) == 0:
        return best
    c, p, nr = counts[rows], prior[rows], n[rows]
    scores = []
    for alpha in ALPHA_GRID:
        ap = alpha * p
        seen = c > 0  # cells without counts add lgamma(αp) − lgamma(αp) = 0
        term = np.where(seen, gammaln(c + ap) - gammaln(np.where(seen, ap, 1.0)), 0.0).sum(axis=1)
        scores.append(gammaln(alpha) - gammaln(nr + alpha) + term)
    scores = np.stack(scores)
    grid = np.asarray(ALPHA_GRID)
    top = np.argmax(scores, axis=0)
    at_shared = scores[int(np.argmin(np.abs(grid - shared)))]
    strong = scores[top, np.arange(len(rows))] - at_shared > _BAYES_FACTOR
    best[rows[strong]] = grid[top[strong]]
    return best


def _cross_validated_alpha(sizes, n_actions, s, a, o_s, o_a, seed: int, folds: int = 5) -> float:
    if len(s) < 2 * folds:
        return 10.0
    fold = np.random.default_rng(seed).permutation(len(s)) % folds
    names = [f"f{k}" for k in range(len(sizes))] + ["action"]
    score = np.zeros(len(ALPHA_GRID))
    for k in range(folds):
        train, test = fold != k, fold == k
        _, prior = _factored_fit(sizes, n_actions, names, s[train], a[train], o_s[train], o_a[train])
        counts, n = _row_counts(prior.shape[0], n_actions, s[train], a[train], o_s[train], o_a[train])
        rows, cols = s[test] * n_actions + a[test], o_s[test] * n_actions + o_a[test]
        c, nn, p = counts[rows, cols], n[rows, 0], prior[rows, cols]
        for i, alpha in enumerate(ALPHA_GRID):
            score[i] += np.log((c + alpha * p) / (nn + alpha)).sum()
    return float(ALPHA_GRID[int(np.argmax(score))])


def plot_confusions(estimate: ObservationModelEstimate, factor_values_names: dict[str, Sequence[str]], path,
                    title: str = "") -> None:
    """One heatmap per state factor and for the action: P(seen | true), each cell
    written out, the error rate in the panel title."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hrcdata.fileio import atomic_output_file

    names = list(estimate.confusions)
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3.6), squeeze=False)
    for ax, name in zip(axes[0], names):
        matrix = estimate.confusions[name]
        labels = list(factor_values_names.get(name, [str(i) for i in range(len(matrix))]))
        ax.imshow(matrix, vmin=0.0, vmax=1.0, cmap="Blues")
        for (i, j), p in np.ndenumerate(matrix):
            ax.text(j, i, f"{p:.2f}", ha="center", va="center", fontsize=7, color="white" if p > 0.6 else "black")
        ax.set_xticks(range(len(labels)), labels, rotation=60, ha="right", fontsize=7)
        ax.set_yticks(range(len(labels)), labels, fontsize=7)
        ax.set(xlabel="seen", ylabel="true", title=f"{name}: {estimate.error_rates[name]:.1%} wrong")
    fig.suptitle(title or f"observation model from {estimate.steps} steps")
    fig.tight_layout()
    with atomic_output_file(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)


def estimate_dataset_models(dataset, agents: Sequence[str] | None = None, alpha: float | None = None,
                            where: str = "the dataset"):
    """Each agent's observation model estimated from a TrajectoryDataset's steps with
    ground truth: (the dataset with the models stored and their summary in its
    provenance, {agent: ObservationModelEstimate}). The `hrcdata obs-model` verb and
    the demo both go through here."""
    agents = _agents_of(dataset.meta, agents, where)
    estimates = {agent: _estimate_agent(dataset, agent, alpha, where) for agent in agents}
    updated = _with_models(dataset, {agent: e.model for agent, e in estimates.items()},
                           {agent: _estimate_record(e) for agent, e in estimates.items()})
    return updated, estimates


def _agents_of(meta, agents, where: str) -> tuple[str, ...]:
    agents = tuple(agents or meta.agents)
    unknown = [a for a in agents if a not in meta.agents]
    if unknown:
        raise BadInputError(f"agent {unknown[0]!r} is not in {where} (agents: {', '.join(meta.agents)})")
    return agents


def _estimate_agent(dataset, agent: str, alpha, where: str) -> ObservationModelEstimate:
    meta, rows = dataset.meta, dataset.steps[dataset.steps["agent"] == agent]
    try:
        return estimate_observation_model([f.name for f in meta.state_factors], meta.factor_sizes, meta.n_actions,
                                          rows["gt_state"].fillna(-1).to_numpy(),
                                          rows["gt_action"].fillna(-1).to_numpy(),
                                          rows["obs_state"].to_numpy(), rows["obs_action"].to_numpy(), alpha=alpha)
    except BadInputError as err:
        raise BadInputError(f"{where}, agent {agent!r}: {err}") from None


def _estimate_record(e: ObservationModelEstimate) -> dict:
    return {"carried_over": False, "estimated_from_steps": e.steps, "error_rates": e.error_rates,
            "rows_from_data": e.rows_from_data, "alpha_median": float(sorted(e.alpha)[len(e.alpha) // 2])}


def _with_models(dataset, models: dict, records: dict):
    """`dataset` with `models` ({agent: model}) in place of those agents' models and
    `records` merged into its provenance's "observation_model" (other agents' kept)."""
    from dataclasses import replace

    from hrcdata.datasets.trajectories import TrajectoryDataset

    meta = dataset.meta
    models = {**(dataset.observation_models or {}), **models}
    single = len(meta.agents) == 1
    updated = TrajectoryDataset(meta, dataset.steps, models[meta.agents[0]] if single else models)
    provenance = dict(meta.provenance)
    before = provenance.get("observation_model")
    provenance["observation_model"] = {**(before if isinstance(before, dict) else {}), **records}
    updated.meta = replace(meta, provenance=provenance)
    return updated


# ----------------------------------------------------------------------------- models from elsewhere
# A real rig's dataset has no ground truth to estimate its model from: the model of the
# same rig's simulated cell, or of a few hand-labelled episodes, is carried over.
def check_carry_over(source_meta, target_meta, agents: Sequence[str], source: str, target: str) -> None:
    """One line when `source`'s observation models cannot serve `target`'s `agents`:
    another domain, other state or action sizes or names, an agent `source` lacks."""
    if source_meta.domain != target_meta.domain:
        raise BadInputError(f"{source} is a {source_meta.domain!r} dataset and {target} a {target_meta.domain!r} one: "
                            f"an observation model carries over only within one domain")
    for what, theirs, mine in (("states", source_meta.n_states, target_meta.n_states),
                               ("actions", source_meta.n_actions, target_meta.n_actions)):
        if theirs != mine:
            raise BadInputError(f"{source} has {theirs} {what} and {target} {mine}: its observation model does not "
                                f"fit (a model carries over only between datasets of the same states and actions)")
    if source_meta.state_factors != target_meta.state_factors or source_meta.action_names != target_meta.action_names:
        raise BadInputError(f"{source} and {target} name their state factors or actions differently: its observation "
                            f"model would be read against other states")
    missing = [a for a in agents if a not in source_meta.agents]
    if missing:
        raise BadInputError(f"{source} has no agent {missing[0]!r} (agents: {', '.join(source_meta.agents)}); "
                            f"pick the agents both have with --agent")


def model_digest(model: np.ndarray) -> str:
    """sha256 of a model's float64 bytes: the same model gives the same digest wherever it is stored."""
    import hashlib
    return hashlib.sha256(np.ascontiguousarray(model, dtype="<f8").tobytes()).hexdigest()


def file_sha256(path) -> str:
    import hashlib
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def file_digests(folder) -> dict[str, str]:
    """sha256 of each file a dataset folder is made of (dataset.json, steps.parquet, models)."""
    from pathlib import Path
    return {file.name: file_sha256(file) for file in sorted(Path(folder).iterdir())
            if file.is_file() and file.suffix in (".json", ".parquet", ".npy")}


@dataclass(frozen=True)
class CarriedModel:
    """An agent's model carried over from another dataset: the model, its provenance
    record, and the estimate where it was estimated from that dataset's ground truth."""

    model: np.ndarray
    record: dict
    estimate: ObservationModelEstimate | None


def _truth_steps(dataset, agent: str) -> int:
    rows = dataset.steps[dataset.steps["agent"] == agent]
    return int((rows["gt_state"].notna() & rows["gt_action"].notna() & (rows["obs_state"] >= 0)
                & (rows["obs_action"] >= 0)).sum())


def _stored_record(source, agent: str) -> dict | None:
    records = source.meta.provenance.get("observation_model")
    return records.get(agent) if isinstance(records, dict) else None


def carry_over_models(target, source, source_path, agents: Sequence[str] | None = None, alpha: float | None = None,
                      where: str = "the dataset"):
    """Each agent's model taken from another dataset `source` (read from `source_path`)
    of the same domain, for `target`, which needs no ground truth (a real rig's steps):
    estimated from `source`'s ground truth where it has some for the agent, else
    `source`'s stored model. (target with the models stored and provenance saying where
    each came from, {agent: CarriedModel}); one line when `source` cannot serve."""
    source_where = str(source_path)
    agents = _agents_of(target.meta, agents, where)
    check_carry_over(source.meta, target.meta, agents, source_where, where)
    base = {"carried_over": True, "from_dataset": source_where, "from_sha256": file_digests(source_path)}
    carried = {}
    for agent in agents:
        estimate, record = None, {**base, "from_agent": agent}
        if _truth_steps(source, agent):
            estimate = _estimate_agent(source, agent, alpha, source_where)
            model = estimate.model
            record.update(_estimate_record(estimate), carried_over=True, model_from="its ground truth")
        elif (model := source.observation_model_for(agent)) is not None:
            record.update(model_from="its stored model", stored_model_provenance=_stored_record(source, agent))
        else:
            raise BadInputError(f"{source_where}, agent {agent!r}: neither steps with ground truth nor a stored "
                                f"observation model to carry over; give a dataset with either")
        record["model_sha256"] = model_digest(model)
        carried[agent] = CarriedModel(model, record, estimate)
    updated = _with_models(target, {a: c.model for a, c in carried.items()}, {a: c.record for a, c in carried.items()})
    return updated, carried


def read_model_file(path, n_states: int, n_actions: int) -> np.ndarray:
    """An [S·A, S·A] model from a .npy file (data only, no pickles), checked."""
    try:
        model = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as err:
        raise BadInputError(f"{path}: unreadable observation model ({err}); expected an [S·A, S·A] .npy") from None
    if not isinstance(model, np.ndarray):
        raise BadInputError(f"{path}: holds several arrays; an observation model is one [S·A, S·A] .npy")
    return validate_observation_model(model, n_states, n_actions, where=str(path))


def observation_model_from(path, meta, agent: str, where: str = "the dataset") -> tuple[np.ndarray, dict]:
    """`agent`'s model from `path`, for a dataset of `meta`: the stored model of a dataset
    folder (checked as `check_carry_over`), or an [S·A, S·A] .npy; (model, a provenance
    record naming the source, its sha256 and the model's)."""
    from pathlib import Path

    path = Path(path)
    if path.is_dir():
        from hrcdata.datasets.trajectories import TrajectoryDataset

        source = TrajectoryDataset.read(path)
        check_carry_over(source.meta, meta, [agent], str(path), where)
        model = source.observation_model_for(agent)
        if model is None:
            raise BadInputError(f"{path} has no observation model for agent {agent!r}; store one first with "
                                f"`hrcdata obs-model {path}` (or `--from` a dataset with ground truth)")
        record = {"from_dataset": str(path), "from_sha256": file_digests(path), "from_agent": agent,
                  "stored_model_provenance": _stored_record(source, agent)}
    else:
        model = read_model_file(path, meta.n_states, meta.n_actions)
        record = {"from_file": str(path), "from_sha256": file_sha256(path)}
    record["model_sha256"] = model_digest(model)
    return model, record


def confusion_plot_path(dataset_dir, agent: str, single: bool):
    from pathlib import Path
    return Path(dataset_dir) / ("observation_model.png" if single else f"observation_model_{agent}.png")
