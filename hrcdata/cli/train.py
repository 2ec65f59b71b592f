"""`hrcdata train LEARNER DATASET --out MODEL_DIR`: fit a tabular IRL learner.

Writes MODEL_DIR/model.json (weights, log posterior, hyperparameters, iterations,
time, metrics when the domain has true weights) and MODEL_DIR/policy.csv (state
name, action name, probability of the learned Boltzmann policy), atomically.
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import click

MODEL_FORMAT = "hrcdata.irl-model/1"


def write_model(out: Path, doc: dict, meta, policy) -> None:
    """model.json + policy.csv into a temporary folder renamed to ``out``."""
    from hrcdata.fileio import write_dir_atomically

    def write_into(tmp: Path):
        (tmp / "model.json").write_text(json.dumps(doc, indent=2) + "\n")
        with open(tmp / "policy.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["state", "action", "probability"])
            for s in range(policy.shape[0]):
                for a in range(policy.shape[1]):
                    w.writerow([meta.state_name(s), meta.action_names[a], f"{policy[s, a]:.10g}"])

    write_dir_atomically(out, write_into)


def fit_and_write(learner: str, dataset, out: Path, dataset_path: Path | str | None = None, mdp_path=None,
                  beta: float = 0.3, prior_mean: float = -1.0, prior_std: float = 0.5 ** 0.5, q: str = "soft",
                  max_iter: int | None = None, seed: int = 0, verbose: bool = False, n_starts: int = 1) -> dict:
    """Fit ``learner`` (a CLI name) on a TrajectoryDataset, write ``out``/model.json and
    policy.csv, and return the model document (weights, log_posterior, hyperparameters,
    iterations, fit_time_s, metrics — ILE/LBA when the domain has true weights, else None)."""
    import numpy as np

    from hrcdata.errors import BadInputError
    from hrcdata.irl.learners import make_learner
    from hrcdata.irl.metrics import evaluate

    # Every learner takes the same Gaussian prior N(prior_mean, prior_std²).
    hp = dict(beta=beta, prior_mean=prior_mean, prior_std=prior_std, q=q, seed=seed, verbose=verbose)
    if learner == "hidden-data-em":
        if n_starts != 1:  # one EM from a prior draw; say so rather than ignore the option
            raise BadInputError("--starts applies to mmap-birl and map-birl; hidden-data-em runs one EM "
                                "from a draw of the prior (vary --seed instead)")
        if max_iter is not None:
            hp["max_em_iter"] = max_iter
    else:
        hp["n_starts"] = n_starts
        if max_iter is not None:
            hp["max_iter"] = max_iter
    model = make_learner(learner, **hp)
    mdp = None
    if mdp_path is not None:
        from hrcdata.irl.mdp import load_npz
        mdp = load_npz(mdp_path)
    started = time.time()
    model.fit(dataset, mdp)
    fitted_mdp = model.mdp_
    doc = {
        "format": MODEL_FORMAT,
        "learner": learner,
        "dataset": None if dataset_path is None else str(dataset_path),
        "domain": dataset.meta.domain,
        "mdp_path": str(mdp_path) if mdp_path else dataset.meta.mdp_path,
        "weights": [float(w) for w in model.weights_],
        "log_posterior": float(model.log_posterior_),
        "hyperparameters": model.hyperparameters,
        "iterations": int(model.n_iter_),
        "evaluations": int(model.n_evaluations_),
        "converged": bool(model.converged_),
        "fit_time_s": round(float(model.fit_time_), 6),
        "started_unix": started,
        "metrics": None,
    }
    if fitted_mdp.true_weights is not None:
        doc["true_weights"] = [float(w) for w in fitted_mdp.true_weights]
        doc["metrics"] = evaluate(fitted_mdp, model.weights_, policy=model.policy_)
    write_model(Path(out), doc, dataset.meta, np.asarray(model.policy_))
    return doc


@click.command("train")
@click.argument("learner", type=click.Choice(["mmap-birl", "map-birl", "hidden-data-em"]))
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option("--mdp", "mdp_path", type=click.Path(path_type=Path), default=None,
              help="Custom MDP .npz (default: the dataset's registered domain).")
@click.option("--beta", type=float, default=0.3, show_default=True, help="Boltzmann temperature β.")
@click.option("--prior-mean", type=float, default=-1.0, show_default=True,
              help="Gaussian prior mean, every learner (initial weights are a draw from the prior).")
@click.option("--prior-std", type=float, default=0.5 ** 0.5, show_default=True,
              help="Gaussian prior std, every learner.")
@click.option("--q", "q_mode", type=click.Choice(["soft", "optimal"]), default="soft", show_default=True,
              help="Soft Bellman Q or hard Q* (BIRL learners).")
@click.option("--max-iter", type=int, default=None, help="Cap on gradient evaluations (EM iterations).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the initial weights.")
@click.option("--starts", "n_starts", type=int, default=1, show_default=True,
              help="BIRL learners: ascents from this many prior samples, best kept.")
@click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="Model folder to write.")
@click.option("--quiet", is_flag=True, help="No progress on stderr.")
def train(learner, dataset, mdp_path, beta, prior_mean, prior_std, q_mode, max_iter, seed, n_starts, out, quiet):
    """Train LEARNER (mmap-birl, map-birl, hidden-data-em) on a trajectory DATASET."""
    from hrcdata.datasets.trajectories import TrajectoryDataset

    ds = TrajectoryDataset.read(dataset)
    doc = fit_and_write(learner, ds, out, dataset_path=dataset, mdp_path=mdp_path, beta=beta, prior_mean=prior_mean,
                        prior_std=prior_std, q=q_mode, max_iter=max_iter, seed=seed, verbose=not quiet,
                        n_starts=n_starts)
    weights = ", ".join(f"{w:.4f}" for w in doc["weights"])
    click.echo(f"{learner}: weights [{weights}], log posterior {doc['log_posterior']:.4f}, "
               f"{doc['iterations']} iterations, {doc['fit_time_s']:.2f}s -> {out}")
    if doc["metrics"] is not None:
        m = doc["metrics"]
        click.echo(f"ILE {m['ile']:.4f}  LBA {m['lba']:.4f}  (ILE of the learned Boltzmann policy "
                   f"{m['ile_boltzmann']:.4f})")
    return 0
