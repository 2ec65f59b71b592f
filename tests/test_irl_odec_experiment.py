"""Table 7.1's experiment (``irl/odec_experiments.py``, ``hrcdata experiment odec-airl``):
the closed team and its expert, the rollout metrics, and the verb end to end."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from hrcdata.cli import main
from hrcdata.errors import BadInputError
from hrcdata.irl import firefighting_open as F
from hrcdata.irl import odec_experiments as X
from hrcdata.irl.dec_airl import AIRLConfig
from hrcdata.irl.dec_ppo import DecPPOConfig
from hrcdata.irl.firefighting_open_data import expert_open_team_dataset
from hrcdata.irl.open_teams import OpenTeamDemonstrations


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@pytest.mark.parametrize("max_agents", [2, 3])
def test_closed_expert_keeps_everyone_present_and_finishes(max_agents):
    roll = X.closed_expert_rollouts(25, max_agents, seed=3)
    assert roll["done"].all() and (roll["length"] < F.MAX_STEPS).all()
    # Every agent present at every step of every episode, and nobody ever calls.
    assert (roll["active"] == roll["length"][:, None]).all()
    steps = np.arange(F.MAX_STEPS)[None, :] < roll["length"][:, None]
    assert (roll["team"][steps] == (1 << max_agents) - 1).all()
    assert not (roll["action"][steps] == F.CALL).any()
    # The same start cells as the open expert's dataset of the same seed (paired design).
    open_ds = expert_open_team_dataset(25, max_agents, seed=3)
    first = open_ds.steps[(open_ds.steps.t == 0) & (open_ds.steps.agent == "agent_0")].sort_values("episode")
    assert (first.gt_state.to_numpy(np.int64) % F.N_CELLS == roll["start"]).all()
    demos = X.demonstrations_from_rollouts(roll, max_agents)
    assert demos.present.all() and demos.terminal.sum() == 25 and len(demos) == roll["length"].sum()


def test_closed_env_starts_everyone_at_the_start_cell_and_a_call_changes_nothing():
    env = X.make_env(4, 3, closed=True, seed=0)
    env.reset()
    assert (env.cells >= 0).all() and (env.cells == env.cells[:, :1]).all() and (env.team == 7).all()
    before = env.cells.copy()
    out = env.step(np.full((4, 3), F.CALL))
    assert (out["called"] == -1).all() and (env.cells == before).all()
    assert np.allclose(out["reward"], -1.0 - 0.5 * 3)


def test_rollout_metrics_on_hand_checked_cases():
    extinguish = lambda local, team: np.full(local.shape, F.EXTINGUISH)  # noqa: E731
    large = F.FIRE_CELLS[0]
    # Three agents at the large fire, always extinguishing: 9 tenths out in 3 steps, then
    # nothing burns down: truncated at 100 steps; reward 9 - 100 - 0.5·3·100 = -241.
    roll = X.rollouts(extinguish, 3, closed=True, start_cells=[large])
    assert roll["length"][0] == 100 and not roll["done"][0]
    assert roll["active"][0].tolist() == [100, 100, 100] and roll["return"][0] == pytest.approx(-241.0)
    # Open, agent_0 alone never calls: (100, 0, 0) active; away from a fire -100 - 50.
    roll = X.rollouts(extinguish, 3, closed=False, start_cells=[4])
    assert roll["active"][0].tolist() == [100, 0, 0] and roll["return"][0] == pytest.approx(-150.0)
    # The scripted expert: steps and reward against the scalar rules (team_step,
    # expert_action) stepped by hand from each start cell.
    for max_agents in (2, 3):
        for closed in (False, True):
            got = X.rollouts(X.expert_act(max_agents), max_agents, closed, start_cells=np.arange(F.N_CELLS))
            for cell in range(F.N_CELLS):
                cells = (cell,) * max_agents if closed else (cell,) + (None,) * (max_agents - 1)
                state = F.TeamState(cells=cells, levels=F.START_LEVELS)
                total, active = 0.0, np.zeros(max_agents, dtype=int)
                while not state.done:
                    acts = [F.expert_action(i, state.team, state.local(i), max_agents) if c is not None else 0
                            for i, c in enumerate(state.cells)]
                    active += [c is not None for c in state.cells]
                    step = F.team_step(state, acts, max_agents)
                    total, state = total + step.reward, step.state
                assert got["length"][cell] == state.t and got["done"][cell]
                assert got["active"][cell].tolist() == active.tolist()
                assert got["return"][cell] == pytest.approx(total)
                # Choice 8: every finished episode removes 18 tenths.
                assert total == pytest.approx(F.TOTAL_LEVELS - state.t - 0.5 * active.sum())
    # The experts' table rows: means over the nine starts; the open team calls agent_1 in
    # (fewer steps active than agent_0), the closed team is everyone throughout.
    open_row, closed_row = X.expert_rows(2)
    assert open_row["active_agent_0"] == pytest.approx(open_row["length"]) and open_row["active_agent_2"] is None
    assert open_row["active_agent_1"] < open_row["active_agent_0"]
    assert closed_row["active_agent_0"] == closed_row["active_agent_1"] == pytest.approx(closed_row["length"])
    assert open_row["finished"] == closed_row["finished"] == 1.0
    # The domain fact odec_experiments' docstring explains: the closed expert finishes
    # sooner with fewer agent-steps, so its reward is higher (-70/9 against -167/18).
    assert closed_row["reward"] == pytest.approx(-70 / 9) and open_row["reward"] == pytest.approx(-167 / 18)


def test_greedy_act_of_the_experts_table_is_the_expert():
    N = 3
    expert = F.expert_table(N)[:1 << N, :N]  # [2^N, N, S]
    tables = np.full((N, 1 << N, F.N_STATES, F.N_ACTIONS), np.nan)
    for team in (1, 3, 7):
        for i in F.team_members(team):
            tables[i, team] = np.eye(F.N_ACTIONS)[expert[team, i]] * 0.5 + 0.5 / F.N_ACTIONS
    for closed in (False, True):
        a = X.evaluate(X.greedy_act(tables), N, closed)
        b = X.evaluate(X.expert_act(N), N, closed)
        assert a == b


@pytest.mark.parametrize("max_agents", [2, 3])
def test_rollout_pairs_equal_the_dataset_path(max_agents):
    ds = expert_open_team_dataset(12, max_agents, seed=5)
    trajectory_seed, _ = np.random.SeedSequence(5).spawn(2)
    roll = X.rollouts(X.expert_act(max_agents), max_agents, closed=False, episodes=12, seed=trajectory_seed)
    a = OpenTeamDemonstrations.from_dataset(ds)
    b = X.demonstrations_from_rollouts(roll, max_agents)
    assert a.fingerprint() == b.fingerprint()
    assert X._start_cells(a) == len(np.unique(roll["start"]))


@pytest.mark.parametrize("max_agents", [2, 3])
def test_closed_expert_dataset_equals_the_closed_rollouts(max_agents):
    """`hrcdata expert firefighting-open --closed`'s dataset holds the closed expert's pairs
    (what Table 7.1's Dec-AIRL trains on), from the open dataset's start cells."""
    ds = expert_open_team_dataset(12, max_agents, seed=5, closed=True)
    assert not ds.steps["absent"].any() and ds.meta.provenance["closed"] is True
    a = OpenTeamDemonstrations.from_dataset(ds)
    b = X.demonstrations_from_rollouts(X.closed_expert_rollouts(12, max_agents, seed=5), max_agents)
    assert a.fingerprint() == b.fingerprint()


def test_train_dec_airl_on_closed_open_team_data_is_the_closed_baseline(tmp_path, capsys):
    """`hrcdata train dec-airl` on an open-team domain's dataset trains the closed team's
    Dec-AIRL (its rollouts in the closed env); open data with absent agents is refused in
    one line that names the flag, and nothing is written."""
    for domain, extra in (("firefighting-open", ["--max-agents", "2"]), ("assembly-open", [])):
        closed, opened = tmp_path / f"{domain}_closed", tmp_path / f"{domain}_open"
        assert main(["expert", domain, "--episodes", "3", "--closed", *extra, "--out", str(closed)]) == 0
        assert main(["expert", domain, "--episodes", "3", *extra, "--out", str(opened)]) == 0
        capsys.readouterr()
        model = tmp_path / f"{domain}_model"
        assert main(["train", "dec-airl", str(opened), "--out", str(model), "--iterations", "1", "--quiet"]) == 2
        assert "--closed" in _error_line(capsys) and not model.exists()
        assert main(["train", "dec-airl", str(closed), "--out", str(model), "--iterations", "1", "--quiet"]) == 0
        doc = json.loads((model / "model.json").read_text())
        assert doc["learner"] == "dec-airl" and doc["domain"] == domain and doc["actor_input"] == "local+team"
        assert doc["demonstrations"]["absent_agent_steps"] == 0


def test_closed_learner_trains_in_the_closed_env_and_refuses_open_pairs():
    cfg = AIRLConfig(iterations=1, seed=0, disc_updates=2, ppo=DecPPOConfig(n_envs=4, n_steps=16, update_epochs=1))
    closed = X.training_demonstrations("dec-airl", 2, seed=0, episodes=3)
    model = X.ClosedTeamDecAIRL(cfg).fit(closed)
    assert (model.env_.cells >= 0).all() and model.n_iter_ == 1
    assert set(model.metrics_) == {"agent_0", "agent_1"}
    open_pairs = X.training_demonstrations("odec-airl", 2, seed=0, episodes=3)
    with pytest.raises(BadInputError, match="closed-team pairs"):
        X.ClosedTeamDecAIRL(cfg).fit(open_pairs)


def test_experiment_rejects_bad_settings():
    with pytest.raises(BadInputError, match="max agents must be 2 or 3"):
        X.OpenTeamExperiment(max_agents=(4,))
    with pytest.raises(BadInputError, match="repeat"):
        X.OpenTeamExperiment(max_agents=(2, 2))
    with pytest.raises(BadInputError, match="iterations"):
        X.OpenTeamExperiment(iterations=0)
    assert len(X.OpenTeamExperiment().tasks()) == 2 * 2 * 3


def test_cli_end_to_end_and_out_rules(tmp_path, capsys):
    out = tmp_path / "exp"
    args = ["experiment", "odec-airl", "--domain", "firefighting-open", "--out", str(out), "--max-agents", "2",
            "--seeds", "2", "--iterations", "1", "--episodes", "2", "--jobs", "1", "--quiet"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "expert-closed" in printed and "episode reward" in printed
    rows = pd.read_csv(out / X.CSV_NAME)
    assert list(rows.columns) == list(X.COLUMNS)
    learned = rows[rows.learner.isin(X.LEARNERS)]
    assert len(learned) == 2 * 2 and sorted(learned.seed.unique()) == [0, 1]
    assert (learned.iterations == 1).all() and learned.active_agent_2.isna().all()
    assert (learned[learned.learner == "dec-airl"].active_agent_1 == learned[learned.learner == "dec-airl"].length).all()
    experts = rows[rows.learner.isin(X.EXPERTS)].set_index("learner")
    assert experts.seed.isna().all() and experts.loc["expert-closed", "reward"] == pytest.approx(-70 / 9)
    assert (out / X.PNG_NAME).read_bytes()[:4] == b"\x89PNG"
    # --out rules: this run's files are refused without --overwrite; a file is no folder.
    assert main(args) == 2 and "pass --overwrite" in _error_line(capsys)
    (tmp_path / "file").write_text("x")
    assert main(args[:5] + [str(tmp_path / "file")] + args[6:]) == 2 and "is a file" in _error_line(capsys)
    # Bad arguments: one line, exit 2, nothing written.
    for bad, words in ((["--max-agents", "4"], "--max-agents must be 2 and/or 3"),
                       (["--max-agents", "2", "3", "--seeds", "0"], "at least one seed"),
                       (["--iterations", "0"], "iterations must be positive"),
                       (["--jobs", "0"], "--jobs must be an integer >= 1")):
        target = tmp_path / "bad"
        assert main(["experiment", "odec-airl", "--out", str(target), *bad]) == 2
        assert words in _error_line(capsys) and not target.exists()
