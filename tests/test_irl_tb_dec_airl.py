"""TB-Dec-AIRL (thesis ch. 8, Algorithm 4): the belief through Dec-AIRL's conditioning
mechanism, resumption, the model folder and the CLI's bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from hrcdata.cli import main
from hrcdata.irl import sorting_typed as T
from hrcdata.irl.belief import BeliefConfig, BeliefModule
from hrcdata.irl.dec_airl import AIRLConfig
from hrcdata.irl.dec_ppo import DecPPOConfig
from hrcdata.irl.sorting_typed_data import TypedEpisodes, expert_typed_dataset
from hrcdata.irl.tb_dec_airl import TBDecAIRL, TypedDecAIRL, TypedDemonstrations, execute, expert_act

SMALL = dict(ppo=DecPPOConfig(n_envs=4, n_steps=32, update_epochs=2), disc_updates=5)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("typed")
    ds = expert_typed_dataset(8, seed=2, max_steps=40)
    ds.write(root / "ds")
    episodes = TypedEpisodes.from_dataset(ds)
    belief = BeliefModule(BeliefConfig(epochs=20, holdout=0.0)).fit(episodes)
    belief.save(root / "belief")
    return root, TypedDemonstrations(episodes, belief)


def test_each_actor_reads_its_own_belief_and_the_baseline_none(data):
    _, demos = data
    model = TBDecAIRL(AIRLConfig(iterations=1, **SMALL)).fit(demos)
    x = torch.as_tensor(demos.episodes.states[0, :10])
    b = torch.rand(10, 4)
    for i in range(2):
        other = b.clone()
        other[:, 2 * (1 - i):2 * (1 - i) + 2] = torch.rand(10, 2)
        mine = b.clone()
        mine[:, 2 * i:2 * i + 2] = torch.tensor([0.0, 1.0])
        assert torch.equal(model.ppo_.logits(x, i, b), model.ppo_.logits(x, i, other))
        assert not torch.equal(model.ppo_.logits(x, i, b), model.ppo_.logits(x, i, mine))
    # The discriminator and the critic read the whole belief (s, b, a, s', b').
    assert model.discriminator_.h[0].in_features == 2 * T.LOCAL_FEATURES + 4
    assert model.ppo_.critic[0].in_features == 2 * T.LOCAL_FEATURES + 4
    assert model.policies_.shape == (2, T.N_STATES, 11, T.N_ACTIONS)
    base = TypedDecAIRL(AIRLConfig(iterations=1, **SMALL)).fit(demos)
    assert base.ppo_.actors[0][0].in_features == T.LOCAL_FEATURES and base.policies_.shape[2] == 1
    assert set(model.metrics_) == set(base.metrics_) == set(T.AGENTS)


def test_resumed_training_is_bit_identical(data, tmp_path):
    _, demos = data
    full = TBDecAIRL(AIRLConfig(iterations=4, **SMALL)).fit(demos)
    ck = tmp_path / "ck.pt"
    TBDecAIRL(AIRLConfig(iterations=2, **SMALL)).fit(demos, checkpoint=ck)
    resumed = TBDecAIRL(AIRLConfig(iterations=4, **SMALL)).fit(demos, checkpoint=ck, resume=True)
    assert np.array_equal(full.policies_, resumed.policies_)


def test_execute_the_expert_with_exact_and_learned_beliefs(data):
    _, demos = data
    exact = execute(expert_act, None, episodes=50, seed=1)
    assert exact["adverse"].sum() == 0 and (exact["sorted"] == exact["reward"]).all()
    # A robot that never changes mode sorts fewer onions than the expert (the belief's use).
    def regular(joint, beliefs):
        a = expert_act(joint, beliefs)
        a[:, 0] = np.where(a[:, 0] >= T.N_TASK_ACTIONS, 0, a[:, 0])
        return a
    assert execute(regular, None, episodes=300, seed=1)["sorted"].mean() < execute(expert_act, None, 300, 1)[
        "sorted"].mean() - 2


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_cli_trains_and_refuses_bad_input_in_one_line(data, tmp_path, capsys):
    root, _ = data

    def train(dataset, belief, out, *more):
        return main(["train", "tb-dec-airl", str(dataset), "--belief", str(belief), "--out", str(out), "--quiet", *more])

    out = tmp_path / "m"
    assert train(root / "ds", root / "belief", out, "--iterations", "1") == 0
    doc = json.loads((out / "model.json").read_text())
    assert doc["actor_input"] == "local+belief" and doc["domain"] == "sorting-typed"
    assert len(open(out / "policy_robot.csv").readlines()) == 1 + T.N_STATES * 11
    # --without-belief: Table 8.1's Dec-AIRL, one policy row per state.
    assert train(root / "ds", root / "belief", tmp_path / "dec", "--iterations", "1", "--without-belief") == 0
    doc = json.loads((tmp_path / "dec" / "model.json").read_text())
    assert doc["learner"] == "typed-dec-airl" and doc["actor_input"] == "local" and doc["belief_bins"] is None
    assert len(open(tmp_path / "dec" / "policy_robot.csv").readlines()) == 1 + T.N_STATES
    capsys.readouterr()
    # A dataset without types: one line, non-zero exit, nothing written.
    from hrcdata.datasets.trajectories import TrajectoryDataset
    ds = TrajectoryDataset.read(root / "ds")
    TrajectoryDataset(ds.meta, ds.steps.drop(columns=["type", "gesture"])).write(tmp_path / "untyped")
    assert train(tmp_path / "untyped", root / "belief", tmp_path / "m2") != 0
    assert "no type and gesture columns" in _error_line(capsys) and not (tmp_path / "m2").exists()
    # A belief model with other type names.
    bad = tmp_path / "bad_belief"
    bad.mkdir()
    (bad / "belief.pt").write_bytes((root / "belief" / "belief.pt").read_bytes())
    doc = json.loads((root / "belief" / "belief.json").read_text())
    (bad / "belief.json").write_text(json.dumps({**doc, "other_types": {"robot": ["Fresh", "Tired"],
                                                                        "human": ["Slow", "Fast"]}}))
    assert train(root / "ds", bad, tmp_path / "m3") != 0
    assert "types" in _error_line(capsys) and not (tmp_path / "m3").exists()
    # A checkpoint of another configuration.
    TBDecAIRL(AIRLConfig(iterations=1, **SMALL)).fit(TypedDemonstrations(
        TypedEpisodes.read(root / "ds"), BeliefModule.load(root / "belief")), checkpoint=tmp_path / ".m4.checkpoint.pt")
    assert train(root / "ds", root / "belief", tmp_path / "m4", "--resume", "--iterations", "2") != 0
    assert "other hyperparameters" in _error_line(capsys) and not (tmp_path / "m4").exists()


def test_table_8_1_command_trains_on_a_given_dataset_and_refuses_another_domains(data, tmp_path, capsys):
    """`hrcdata experiment tb-dec-airl --dataset DS` (e.g. `extract --typed`'s): every seed
    trains on DS; the CSV holds the expert's row and both learners' with DS's episode count;
    a dataset of another domain is one line before any work, nothing written."""
    import pandas as pd

    from hrcdata.irl.team_data import expert_team_dataset

    root, _ = data
    out = tmp_path / "t81"
    assert main(["experiment", "tb-dec-airl", "--dataset", str(root / "ds"), "--seeds", "1", "--iterations", "1",
                 "--eval-episodes", "10", "--jobs", "1", "--quiet", "--out", str(out)]) == 0
    assert f"trained on {root / 'ds'}" in capsys.readouterr().out
    table = pd.read_csv(out / "tb_dec_airl.csv")
    assert set(table["learner"]) == {"expert", "tb-dec-airl", "dec-airl"}
    assert (table.loc[table.learner != "expert", "train_episodes"] == 8).all() and (out / "tb_dec_airl.png").is_file()
    expert_team_dataset(2, seed=0, max_steps=10).write(tmp_path / "untyped")
    assert main(["experiment", "tb-dec-airl", "--dataset", str(tmp_path / "untyped"), "--out",
                 str(tmp_path / "t2"), "--quiet"]) == 2
    assert "domain 'sorting-team'" in _error_line(capsys) and not (tmp_path / "t2").exists()
