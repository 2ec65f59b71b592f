"""The harness the team learners share: seeding, the iteration loop, checkpoints and
bit-identical resumption, progress, evaluation.

A learner (``DecAIRL``, ``CentralAIRL``, ``BehaviourCloning``) subclasses
``TeamLearner`` and supplies ``_setup(demos)`` (networks, optimisers, environment),
``_iteration()`` (one training iteration; returns its metrics), ``_state()`` /
``_load_state(state)`` (everything a resumed run needs) and ``policy_tables()``, and
may override ``score(tables)`` (LBA per agent; the sorting team's by default).
``fit(demos, checkpoint=PATH, resume=...)`` then runs ``config.iterations``
iterations, saving a checkpoint every ``checkpoint_every`` of them and at the end.

Checkpoints are ``torch.save`` dicts of plain data (state dicts, tensors, strings,
numbers), read back with ``torch.load(..., weights_only=True)``; they hold the
learner's name, its configuration, the fingerprint of the demonstrations, the
iteration, every network and optimiser state, the numpy generators' states and the
environment's state, so a resumed run continues bit-identically (same device, same
torch build, one thread). A checkpoint for another learner, configuration or
dataset, or a damaged file, is refused in one line.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from hrcdata.errors import BadInputError
from hrcdata.irl import team_metrics
from hrcdata.irl.team_data import TeamDemonstrations

CHECKPOINT_FORMAT = "hrcdata.team-checkpoint/1"


def resolve_device(device: str) -> torch.device:
    """A torch device; ``cuda`` without a visible GPU is one clear error."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as err:
        raise BadInputError(f"--device {device!r} is not a torch device ({err}); use cpu or cuda") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise BadInputError(f"--device {device}: torch {torch.__version__} sees no CUDA GPU on this machine; "
                            f"use --device cpu")
    if dev.type not in ("cpu", "cuda"):
        raise BadInputError(f"--device {device}: only cpu and cuda are supported")
    return dev


def config_json(config) -> str:
    """The hyperparameters a checkpoint must share with the run resuming it: all but
    ``iterations`` (a resumed run may train longer)."""
    doc = dataclasses.asdict(config)
    doc.pop("iterations", None)
    return json.dumps(doc, sort_keys=True)


class TeamLearner:
    """Base of the team learners (module docstring); scikit-learn style: hyperparameters
    in ``config``, learned state in attributes ending in ``_`` after ``fit``."""

    name = ""
    actor_input = "local"  # what the actors condition on (dec_ppo.ACTOR_INPUTS)
    config_class: type = object

    def __init__(self, config=None, device: str = "cpu"):
        self.config = config if config is not None else self.config_class()
        self.device = resolve_device(device)

    # -------------------------------------------------------------- subclass hooks
    def _setup(self, demos: TeamDemonstrations) -> None:
        raise NotImplementedError

    def _iteration(self) -> dict:
        raise NotImplementedError

    def _state(self) -> dict:
        raise NotImplementedError

    def _load_state(self, state: dict) -> None:
        raise NotImplementedError

    def policy_tables(self) -> np.ndarray:
        raise NotImplementedError

    def score(self, tables: np.ndarray) -> dict:
        """LBA per agent of policy tables ({agent: {"lba": ...}}); the sorting team's by default."""
        return team_metrics.learned_behavior_accuracy(tables)

    # -------------------------------------------------------------- training loop
    def fit(self, demos: TeamDemonstrations, checkpoint: str | Path | None = None, resume: bool = False,
            checkpoint_every: int = 10, progress: Callable[[dict], None] | None = None,
            log_every: int = 10) -> "TeamLearner":
        """Train for ``config.iterations`` iterations (from the checkpoint's iteration
        when ``resume``); ``progress`` receives the metrics every ``log_every`` iterations."""
        if checkpoint_every < 1 or log_every < 1:
            raise BadInputError("checkpoint_every and log_every must be positive")
        if resume and checkpoint is None:
            raise BadInputError("resume needs a checkpoint path")
        self.demos_ = demos
        self._setup(demos)
        self.history_: list[dict] = []
        self.n_iter_ = 0
        elapsed = 0.0
        if resume:
            elapsed = self._restore(Path(checkpoint), demos)
        total = int(self.config.iterations)
        if self.n_iter_ > total:
            raise BadInputError(f"{checkpoint}: the checkpoint is at iteration {self.n_iter_}, past the "
                                f"{total} iterations asked for; ask for more")
        started = time.perf_counter()
        while self.n_iter_ < total:
            metrics = self._iteration()
            self.n_iter_ += 1
            metrics = {"iteration": self.n_iter_, **metrics}
            if self.n_iter_ % log_every == 0 or self.n_iter_ == total:
                for agent, m in self.score(self.policy_tables()).items():
                    metrics[f"lba_{agent}"] = m["lba"]
                self.history_.append(metrics)
                if progress is not None:
                    progress({**metrics, "elapsed_s": elapsed + time.perf_counter() - started})
            if checkpoint is not None and (self.n_iter_ % checkpoint_every == 0 or self.n_iter_ == total):
                self.save_checkpoint(Path(checkpoint), elapsed + time.perf_counter() - started)
        self.fit_time_ = elapsed + time.perf_counter() - started
        self.policies_ = self.policy_tables()
        self.metrics_ = self.score(self.policies_)
        return self

    # -------------------------------------------------------------- checkpoints
    def save_checkpoint(self, path: Path, elapsed_s: float = 0.0) -> Path:
        from hrcdata.fileio import atomic_output_file

        doc = {"format": CHECKPOINT_FORMAT, "learner": self.name, "config": config_json(self.config),
               "fingerprint": self.demos_.fingerprint(), "iteration": int(self.n_iter_),
               "history": json.dumps(self.history_), "elapsed_s": float(elapsed_s), "state": self._state()}
        with atomic_output_file(path, "wb") as f:
            torch.save(doc, f)
        return path

    def _restore(self, path: Path, demos: TeamDemonstrations) -> float:
        if not path.is_file():
            raise BadInputError(f"{path}: no checkpoint to resume from; train without --resume")
        try:
            doc = torch.load(path, map_location=self.device, weights_only=True)
        except Exception as err:  # a truncated zip, a foreign pickle: several exception types
            raise BadInputError(f"{path}: unreadable checkpoint ({type(err).__name__}: "
                                f"{str(err).splitlines()[0] if str(err) else ''}); "
                                f"delete it and train again without --resume") from None
        if not isinstance(doc, dict) or doc.get("format") != CHECKPOINT_FORMAT:
            raise BadInputError(f"{path}: not an hrcdata team checkpoint (format "
                                f"{doc.get('format') if isinstance(doc, dict) else type(doc).__name__!r})")
        if doc.get("learner") != self.name:
            raise BadInputError(f"{path}: checkpoint of learner {doc.get('learner')!r}, not {self.name!r}")
        if doc.get("config") != config_json(self.config):
            raise BadInputError(f"{path}: checkpoint trained with other hyperparameters "
                                f"({doc.get('config')}); resume with the same ones or train anew")
        if doc.get("fingerprint") != demos.fingerprint():
            raise BadInputError(f"{path}: checkpoint trained on other demonstrations; resume on the same dataset")
        try:
            self._load_state(doc["state"])
        except (KeyError, RuntimeError, ValueError, TypeError) as err:
            raise BadInputError(f"{path}: incompatible checkpoint state ({type(err).__name__}: "
                                f"{str(err).splitlines()[0]})") from None
        self.n_iter_ = int(doc["iteration"])
        self.history_ = json.loads(doc["history"])
        return float(doc["elapsed_s"])


def modules_state(**modules) -> dict:
    """state_dict() of each named module or optimiser."""
    return {name: m.state_dict() for name, m in modules.items()}


def load_modules_state(state: dict, **modules) -> None:
    for name, m in modules.items():
        m.load_state_dict(state[name])
