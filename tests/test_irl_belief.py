"""The belief module (thesis 8.1.2): a GRU per agent, measured against the exact Eq. 8.1 update."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from hrcdata.errors import BadInputError
from hrcdata.irl import sorting_typed as T
from hrcdata.irl.belief import BeliefConfig, BeliefModule, compare_with_exact, tokens_of
from hrcdata.irl.sorting_typed_data import TypedEpisodes, expert_typed_dataset


@pytest.fixture(scope="module")
def trained():
    torch.set_num_threads(1)
    episodes = TypedEpisodes.from_dataset(expert_typed_dataset(24, seed=7, occlusion=0.1, max_steps=60))
    return BeliefModule(BeliefConfig(epochs=120, holdout=0.25)).fit(episodes), episodes


def test_the_trained_gru_is_close_to_the_exact_update_on_held_out_episodes(trained):
    model, _ = trained
    held = TypedEpisodes.from_dataset(expert_typed_dataset(30, seed=99, max_steps=60))
    m = compare_with_exact(model, held)["robot"]
    # A belief that ignored the actions (the share of fatigued steps) is off by ~0.3 on average.
    exact = T.exact_beliefs(held.actions[:, :, 1], 0)[..., 1]
    constant = np.abs(exact - (held.types[:, :, 1] == 1).mean()).mean()
    assert constant > 0.2 and m["mean_abs_error"] < min(0.08, constant / 3), (m, constant)
    assert abs(m["accuracy_gru"] - m["accuracy_exact"]) < 0.05
    assert model.metrics_["heldout"]["robot"]["steps"] > 0


def test_stepping_one_token_at_a_time_gives_the_whole_sequence_beliefs(trained):
    model, episodes = trained
    other = episodes.actions[:3, :, 1]
    full = model.beliefs(other, 0)
    h, tok, seq = model.start(3)[0], tokens_of(other), []
    for t in range(other.shape[1]):
        h, b = model.step(h, tok[:, t], 0)
        seq.append(b)
    assert np.allclose(np.stack(seq, axis=1), full, atol=1e-6)
    assert np.allclose(full.sum(axis=-1), 1.0)


def test_save_load_round_trip_and_foreign_models_are_refused(trained, tmp_path):
    model, episodes = trained
    model.save(tmp_path / "b")
    back = BeliefModule.load(tmp_path / "b")
    assert back.fingerprint() == model.fingerprint()
    assert np.allclose(back.beliefs(episodes.actions[:2, :, 0], 1), model.beliefs(episodes.actions[:2, :, 0], 1))
    doc = json.loads((tmp_path / "b" / "belief.json").read_text())
    for key, value, message in (("domain", "sorting-team", "for domain 'sorting-team'"),
                                ("other_types", {"robot": ["Rested", "Tired"], "human": ["A", "B"]}, "types")):
        (tmp_path / key).mkdir()
        (tmp_path / key / "belief.pt").write_bytes((tmp_path / "b" / "belief.pt").read_bytes())
        (tmp_path / key / "belief.json").write_text(json.dumps({**doc, key: value}))
        with pytest.raises(BadInputError, match=message):
            BeliefModule.load(tmp_path / key)
    with pytest.raises(BadInputError, match="no belief.json"):
        BeliefModule.load(tmp_path)
