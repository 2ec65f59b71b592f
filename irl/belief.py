"""The belief module of TB-Dec-AIRL (thesis 8.1.2, Fig. 8.2): one GRU per agent that turns
the other agent's actions into a belief over the other's type.

"For implementation purposes, we use a GRU-cell (Cho et al., 2014) to represent our
belief module ... Each agent's belief update was represented using a pretrained GRU model,
which was trained with ground truth labels from the Gym environment and hand-coded policy
actions" (8.1.2, 8.2). Agent i's GRU reads, at step t, a token for the other agent's action
at t − 1 (one-hot over the domain's actions, plus "unseen" for an occluded step and
"start" at t = 0), updates its hidden state h, and gives b_i^t = softmax(W·h + c) over the
other's types: the predictive belief the agent acts on at t (``sorting_typed``'s
docstring). Trained by cross-entropy against the other's true type at t (the ``type``
column), its minimiser is the posterior P(θ_j^t | a_j^{0..t−1}): what Eq. 8.1's exact
update computes (``sorting_typed.TypeFilter``), against which it is measured on held-out
episodes (``compare_with_exact``: mean and largest |b_GRU − b_exact| of b(type 1), and
how often each one's most probable type is the true one).

``BeliefModule(config).fit(episodes)``, then ``beliefs(actions, agent)`` [n, T, 2] along
whole episodes, ``start(n)`` / ``step(h, tokens, agent)`` one step at a time (the
rollouts), ``save(MODEL_DIR)`` / ``BeliefModule.load(MODEL_DIR)``. A model folder holds
``belief.json`` (format, domain, agents, the type names each agent believes in, action
names, hyperparameters, dataset and fingerprint, metrics) and ``belief.pt`` (the GRUs'
state dicts, read with ``torch.load(..., weights_only=True)``). ``load`` with
``expect_domain`` / ``expect_types`` refuses a model for another domain or with other
type names in one line.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from hrcdata.errors import BadInputError
from hrcdata.fileio import read_json_document, read_weights_document, write_dir_atomically
from hrcdata.irl import sorting_typed as T
from hrcdata.irl.sorting_typed_data import TypedEpisodes

MODEL_FORMAT = "hrcdata.belief-model/1"
WEIGHTS_FORMAT = "hrcdata.belief-weights/1"
MODEL_FILE, WEIGHTS_FILE = "belief.json", "belief.pt"
UNSEEN, START = T.N_ACTIONS, T.N_ACTIONS + 1
N_TOKENS = T.N_ACTIONS + 2


@dataclass(frozen=True)
class BeliefConfig:
    """Belief-module hyperparameters (the thesis gives none: a small GRU that fits in seconds)."""

    hidden: int = 16
    epochs: int = 200
    learning_rate: float = 1e-2
    holdout: float = 0.2  # share of the episodes held out to measure against the exact update
    seed: int = 0

    def __post_init__(self):
        if self.hidden < 1 or self.epochs < 1 or self.learning_rate <= 0:
            raise BadInputError("belief: hidden and epochs must be positive, the learning rate too")
        if not 0.0 <= self.holdout < 1.0:
            raise BadInputError(f"belief: holdout must be in [0, 1), got {self.holdout}")


class BeliefGRU(nn.Module):
    """One agent's GRU and read-out (module docstring); ``nn.GRU`` runs whole episodes in
    one fused call, ``step`` one step at a time (the same weights)."""

    def __init__(self, hidden: int, n_types: int = 2):
        super().__init__()
        self.gru = nn.GRU(N_TOKENS, hidden, batch_first=True)
        self.head = nn.Linear(hidden, n_types)

    def step(self, h: torch.Tensor, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(hidden [n, H], logits [n, types]) after one token per row."""
        out, h = self.gru(F.one_hot(tokens, N_TOKENS).float()[:, None], h[None])
        return h[0], self.head(out[:, 0])

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        """Logits [n, T, types] for token sequences [n, T] (from a zero hidden state)."""
        out, _ = self.gru(F.one_hot(tokens, N_TOKENS).float())
        return self.head(out)


def tokens_of(other_actions: np.ndarray) -> np.ndarray:
    """[n, T] GRU tokens from the other agent's actions [n, T] (−1 unseen): the token at t
    is the action at t − 1, START at t = 0."""
    a = np.asarray(other_actions, dtype=np.int64)
    tok = np.where(a < 0, UNSEEN, a)
    return np.concatenate([np.full((len(a), 1), START, dtype=np.int64), tok[:, :-1]], axis=1)


class BeliefModule:
    """The two agents' belief GRUs (module docstring)."""

    def __init__(self, config: BeliefConfig = BeliefConfig()):
        self.config = config
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed)
            self.nets = nn.ModuleList([BeliefGRU(config.hidden) for _ in T.AGENTS])
        self.domain = T.NAME
        self.other_types = {agent: T.TYPES[T.AGENTS[1 - i]] for i, agent in enumerate(T.AGENTS)}
        self.metrics_: dict = {}
        self.info_: dict = {}

    # ------------------------------------------------------------------ training
    def fit(self, episodes: TypedEpisodes) -> "BeliefModule":
        """Train each agent's GRU on the other's actions and true types; measure the
        held-out episodes against the exact update."""
        cfg = self.config
        rng = np.random.default_rng(cfg.seed)
        order = rng.permutation(len(episodes))
        n_hold = int(round(cfg.holdout * len(episodes)))
        if len(episodes) - n_hold < 1:
            raise BadInputError(f"belief: {len(episodes)} episode(s) leave none to train on after holding out "
                                f"{n_hold}; write more episodes or lower the holdout")
        train, held = episodes.subset(np.sort(order[n_hold:])), episodes.subset(np.sort(order[:n_hold]))
        t0 = time.perf_counter()
        losses = {}
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed + 1)
            for i, agent in enumerate(T.AGENTS):
                tokens = torch.as_tensor(tokens_of(train.actions[:, :, 1 - i]))
                target = torch.as_tensor(train.types[:, :, 1 - i])
                known = target >= 0
                if not bool(known.any()):
                    raise BadInputError(f"belief: no known type of the {T.AGENTS[1 - i]} to train {agent}'s belief on")
                opt = torch.optim.Adam(self.nets[i].parameters(), lr=cfg.learning_rate)
                for _ in range(cfg.epochs):
                    logits = self.nets[i](tokens)
                    loss = F.cross_entropy(logits[known], target[known])
                    opt.zero_grad()
                    loss.backward()
                    nn.utils.clip_grad_norm_(self.nets[i].parameters(), 1.0)
                    opt.step()
                losses[agent] = float(loss.detach())
        self.fit_time_ = time.perf_counter() - t0
        self.metrics_ = {"train_loss": losses, "train_episodes": len(train), "heldout_episodes": len(held),
                         "heldout": compare_with_exact(self, held) if len(held) else None}
        self.info_ = {"fingerprint": episodes.fingerprint(), "fit_time_s": round(self.fit_time_, 3)}
        return self

    # ------------------------------------------------------------------ inference
    @torch.no_grad()
    def beliefs(self, other_actions: np.ndarray, agent: int) -> np.ndarray:
        """Agent ``agent``'s beliefs [n, T, 2] along the other's actions [n, T] (−1 unseen)."""
        tokens = torch.as_tensor(tokens_of(other_actions))
        return torch.softmax(self.nets[agent](tokens).double(), -1).numpy()

    def start(self, n: int) -> list[torch.Tensor]:
        """Both agents' hidden states at an episode's start."""
        return [torch.zeros(n, self.config.hidden) for _ in T.AGENTS]

    @torch.no_grad()
    def step(self, h: torch.Tensor, tokens: np.ndarray, agent: int) -> tuple[torch.Tensor, np.ndarray]:
        """One step of agent ``agent``'s GRU: (new hidden [n, H], belief [n, 2])."""
        h, logits = self.nets[agent].step(h, torch.as_tensor(np.asarray(tokens, dtype=np.int64)))
        return h, torch.softmax(logits.double(), -1).numpy()

    # ------------------------------------------------------------------ files
    def doc(self) -> dict:
        return {"format": MODEL_FORMAT, "domain": self.domain, "agents": list(T.AGENTS),
                "other_types": {a: list(v) for a, v in self.other_types.items()}, "action_names": list(T.ACTIONS),
                "config": asdict(self.config), "weights": WEIGHTS_FILE, **self.info_, "metrics": self.metrics_}

    def save(self, out: str | Path, dataset: str | Path | None = None) -> dict:
        doc = {**self.doc(), "dataset": None if dataset is None else str(dataset)}

        def write_into(tmp: Path):
            torch.save({"format": WEIGHTS_FORMAT, "state": self.nets.state_dict()}, tmp / WEIGHTS_FILE)
            (tmp / MODEL_FILE).write_text(json.dumps(doc, indent=2) + "\n")

        write_dir_atomically(Path(out), write_into)
        return doc

    @classmethod
    def load(cls, model_dir: str | Path, expect_domain: str | None = T.NAME) -> "BeliefModule":
        """A belief model folder; one line if it is not one, or is for another domain, other
        agents, other type names or other actions than this domain's."""
        model_dir = Path(model_dir)
        path = model_dir / MODEL_FILE
        if not path.is_file():
            raise BadInputError(f"{model_dir}: no {MODEL_FILE}; train a belief model with `hrcdata train belief`")
        doc = read_json_document(path, MODEL_FORMAT, "belief model")
        if expect_domain is not None and doc.get("domain") != expect_domain:
            raise BadInputError(f"{path}: a belief model for domain {doc.get('domain')!r}, not {expect_domain!r}; "
                                f"train one on a {expect_domain} dataset with `hrcdata train belief`")
        want = {a: list(T.TYPES[T.AGENTS[1 - i]]) for i, a in enumerate(T.AGENTS)}
        if doc.get("agents") != list(T.AGENTS) or doc.get("other_types") != want:
            raise BadInputError(f"{path}: agents {doc.get('agents')} believing in types {doc.get('other_types')}; "
                                f"{T.NAME} needs {want}")
        if doc.get("action_names") != list(T.ACTIONS):
            raise BadInputError(f"{path}: read actions {doc.get('action_names')}, not {T.NAME}'s {list(T.ACTIONS)}")
        try:
            config = BeliefConfig(**doc["config"])
        except (KeyError, TypeError) as err:
            raise BadInputError(f"{path}: bad config ({err})") from None
        weights = read_weights_document(model_dir / WEIGHTS_FILE, WEIGHTS_FORMAT, "belief weights",
                                        "hrcdata train belief")
        model = cls(config)
        try:
            model.nets.load_state_dict(weights["state"])
        except (KeyError, RuntimeError) as err:
            raise BadInputError(f"{model_dir / WEIGHTS_FILE}: weights do not fit the config "
                                f"({str(err).splitlines()[0]})") from None
        model.metrics_ = doc.get("metrics", {})
        model.info_ = {k: doc[k] for k in ("fingerprint", "fit_time_s") if k in doc}
        return model

    def fingerprint(self) -> str:
        """What a TB-Dec-AIRL checkpoint must share with the belief it resumes with."""
        import hashlib

        h = hashlib.sha256()
        for k, v in sorted(self.nets.state_dict().items()):
            h.update(k.encode())
            h.update(v.detach().cpu().numpy().astype("<f4").tobytes())
        return h.hexdigest()


def compare_with_exact(model: BeliefModule, episodes: TypedEpisodes) -> dict:
    """Per agent, on ``episodes``: the GRU's b(type 1) against Eq. 8.1's exact update
    (mean and largest absolute error over the steps whose true type is known) and the share
    of those steps where each one's most probable type is the true one."""
    out = {}
    for i, agent in enumerate(T.AGENTS):
        other = episodes.actions[:, :, 1 - i]
        gru = model.beliefs(other, i)[..., 1]
        exact = T.exact_beliefs(other, i)[..., 1]
        truth = episodes.types[:, :, 1 - i]
        known = truth >= 0
        err = np.abs(gru - exact)[known]
        out[agent] = {"mean_abs_error": float(err.mean()), "max_abs_error": float(err.max()),
                      "accuracy_gru": float(((gru > 0.5) == (truth == 1))[known].mean()),
                      "accuracy_exact": float(((exact > 0.5) == (truth == 1))[known].mean()),
                      "steps": int(known.sum())}
    return out
