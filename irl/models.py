"""The model folder a trained tabular learner is saved as, and the fit that writes it.

    MODEL_DIR/
      model.json    format, learner, dataset, domain, agent, feature names, weights, log
                    posterior, hyperparameters, iterations, time, and the metrics (ILE,
                    LBA, ...) when the domain has true weights
      policy.csv    state name, action name, probability of the learned Boltzmann policy

Written atomically (a temporary folder renamed into place).
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np

from hrcdata.datasets.trajectories import DatasetMeta, TrajectoryDataset
from hrcdata.errors import BadInputError
from hrcdata.fileio import read_json_document, write_dir_atomically
from hrcdata.irl.learners import make_learner

MODEL_FORMAT = "hrcdata.irl-model/1"


def write_model(out: Path, doc: dict, meta: DatasetMeta, policy: np.ndarray) -> Path:
    """model.json + policy.csv into a temporary folder renamed to ``out``."""

    def write_into(tmp: Path):
        (tmp / "model.json").write_text(json.dumps(doc, indent=2) + "\n")
        with open(tmp / "policy.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["state", "action", "probability"])
            for s in range(policy.shape[0]):
                for a in range(policy.shape[1]):
                    w.writerow([meta.state_name(s), meta.action_names[a], f"{policy[s, a]:.10g}"])

    return write_dir_atomically(out, write_into)


def read_model(path: str | Path) -> dict:
    """model.json of a model folder, checked for its format."""
    file = Path(path) / "model.json"
    if not file.is_file():
        raise BadInputError(f"{path}: not a model folder (no model.json)")
    return read_json_document(file, MODEL_FORMAT, "model")


def fit_and_write(learner: str, dataset: TrajectoryDataset, out: Path, *, hyperparameters: dict | None = None,
                  dataset_path: Path | str | None = None, mdp_path=None, agent: str | None = None,
                  observation_model: dict | None = None) -> dict:
    """Fit ``learner`` (a registered name) with ``hyperparameters`` (the fields of its
    config; the config's defaults for the rest) on ``agent``'s trajectories, write
    ``out``/model.json and policy.csv, and return the model document.
    ``observation_model``: where the agent's model came from when it is not the
    dataset's own (`train --observation-model`), recorded in model.json."""
    from hrcdata.irl.common import learning_agent
    from hrcdata.irl.metrics import evaluate

    model = make_learner(learner, **(hyperparameters or {}))
    mdp = None
    if mdp_path is not None:
        from hrcdata.irl.mdp import load_npz
        mdp = load_npz(mdp_path)
    agent = learning_agent(dataset, agent)
    started = time.time()
    model.fit(dataset, mdp, agent=agent)
    fitted_mdp = model.mdp_
    doc = {
        "format": MODEL_FORMAT,
        "learner": learner,
        "dataset": None if dataset_path is None else str(dataset_path),
        "domain": dataset.meta.domain,
        "agent": agent,
        "mdp_path": str(mdp_path) if mdp_path else dataset.meta.mdp_path,
        "feature_names": list(fitted_mdp.feature_names) if fitted_mdp.feature_names else None,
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
    if observation_model is not None:
        doc["observation_model"] = observation_model
    if fitted_mdp.true_weights is not None:
        doc["true_weights"] = [float(w) for w in fitted_mdp.true_weights]
        doc["metrics"] = evaluate(fitted_mdp, model.weights_, policy=model.policy_)
    write_model(Path(out), doc, dataset.meta, np.asarray(model.policy_))
    return doc
