"""`hrcdata export`: a sorting-team dataset extracted from a recording, written by
Minari, imitation and Hugging Face datasets and read back by the same libraries (the
counts, the occlusion, the factors and actions by name, the rewards), and the bad
inputs of the verb. imitation runs in its own environment (.venv/imitation, made by
`bash tools/setup.sh --extras imitation`): its test is skipped where that is missing."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hrcdata.cli import main
from hrcdata.datasets.trajectories import TrajectoryDataset

ROOT = Path(__file__).resolve().parents[1]


class _HumanHidden:
    """The oracle perception with the human's hand out of view in the middle third of
    the frames: the extracted human steps there are occluded."""

    def __new__(cls):
        from hrcdata.labelers.scene import SceneFrame
        from hrcdata.labelers.sorting.truth import OraclePerception

        class Hiding(OraclePerception):
            def scene_frames(self, recording, rig=None, on_synced=None):
                frames = super().scene_frames(recording, rig, on_synced)
                a, b = len(frames) // 3, 2 * len(frames) // 3
                return [SceneFrame(f.stamp_ns, {**f.hands, "human": None}, f.onions) if a <= k < b else f
                        for k, f in enumerate(frames)]
        return Hiding()


@pytest.fixture(scope="module")
def extracted(tmp_path_factory) -> Path:
    """One 16 s recording of the sorting cell at 16x12 pixels, extracted (oracle
    perception, rule labeler, the human hidden for a third of it) into a dataset."""
    pytest.importorskip("pybullet")
    from hrcdata.extraction import extract_episode, to_dataset
    from hrcdata.labelers.sorting.rules import RuleLabeler

    out = tmp_path_factory.mktemp("export")
    assert main(["record", "sorting", "--episodes", "1", "--seconds", "16", "--width", "16", "--height", "12",
                 "--jobs", "1", "--quiet", "--out", str(out / "rec")]) == 0
    (recording,) = sorted((out / "rec").glob("*.mcap"))
    ds = to_dataset([extract_episode(recording, _HumanHidden(), RuleLabeler())], {"generator": "tests/test_export"})
    path = ds.write(out / "ds")
    steps = TrajectoryDataset.read(path).steps
    assert steps[steps["agent"] == "human"]["occluded"].any() and not steps[steps["agent"] == "robot"]["occluded"].any()
    return path


def _true_reward(agent):
    from hrcdata.irl.domains import get_domain

    mdp = get_domain("sorting-team").for_agent(agent).mdp
    return mdp.reward(mdp.true_weights)


def _export(*args) -> int:
    return main(["export", *map(str, args)])


def test_minari_round_trips_each_agent(extracted, tmp_path, monkeypatch):
    minari = pytest.importorskip("minari")
    ds = TrajectoryDataset.read(extracted)
    assert _export(extracted, "--format", "minari", "--out", tmp_path / "m") == 0
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "m"))
    meta = ds.meta
    for agent in meta.agents:
        loaded = minari.load_dataset(f"hrcdata/sorting-team/{agent}-v0")
        rows = ds.steps[ds.steps["agent"] == agent].sort_values(["episode", "t"])
        assert loaded.total_episodes == rows["episode"].nunique() and loaded.total_steps == len(rows)
        doc = loaded.storage.metadata["hrcdata"]
        assert doc["counts"]["occluded_steps"] == int(rows["occluded"].sum())
        assert [f["name"] for f in doc["state_factors"]] == ["onion", "eef", "prediction", "interaction"]
        assert doc["rewards"]["known"] and doc["provenance"]["recordings"][0]["sha256"]
        (episode,) = loaded.iterate_episodes()
        # Observations: the factor values, the not-seen value (the factor's size) where occluded.
        sizes = np.array(meta.factor_sizes)
        obs = episode.observations
        assert obs.shape == (len(rows) + 1, 4) and (obs[-1] == sizes).all()
        occluded = rows["occluded"].to_numpy()
        assert (episode.infos["occluded"][:-1] == occluded).all()
        assert ((obs[:-1] == sizes).all(axis=1) == occluded).all()
        seen = ~occluded
        states = [meta.state_index(v) for v in obs[:-1][seen]]
        assert states == rows["obs_state"].to_numpy()[seen].tolist()
        names = [doc["action_names"][a] if a < meta.n_actions else None for a in episode.actions]
        assert names == [meta.action_names[a] if a >= 0 else None for a in rows["obs_action"]]
        value_names = [doc["state_factors"][k]["values"][v] for k, v in enumerate(obs[0])]
        assert "(" + ", ".join(f"{f}={v}" for f, v in zip(["onion", "eef", "prediction", "interaction"],
                                                             value_names)) + ")" == meta.state_name(
            int(rows["obs_state"].iloc[0])) or occluded[0]
        # Rewards: the domain's true R(s, a) on the seen steps, 0 on the occluded ones.
        R = _true_reward(agent)
        expected = np.where(seen, R[rows["obs_state"].clip(0), rows["obs_action"].clip(0)], 0.0)
        assert np.allclose(episode.rewards, expected)
        assert episode.truncations[-1] and not episode.truncations[:-1].any() and not episode.terminations.any()
        model = np.array(doc["observation_model"]["by_agent"][agent]) if doc["observation_model"] else None
        assert model is None or np.allclose(model, ds.observation_model_for(agent))


def test_minari_team_joins_the_agents_steps_in_time(extracted, tmp_path, monkeypatch):
    minari = pytest.importorskip("minari")
    from hrcdata.irl.team_data import joint_steps_by_stamp

    ds = TrajectoryDataset.read(extracted)
    assert ds.meta.provenance["step_alignment"] == "per-agent"
    assert _export(extracted, "--format", "minari", "--agent", "team", "--state", "index",
                   "--out", tmp_path / "t") == 0
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "t"))
    loaded = minari.load_dataset("hrcdata/sorting-team/team-v0")
    joined = joint_steps_by_stamp({a: ds.steps[ds.steps["agent"] == a] for a in ds.meta.agents})
    assert loaded.total_steps == len(joined["human"])
    (episode,) = loaded.iterate_episodes()
    assert set(episode.observations) == {"robot", "human"}
    human = joined["human"]
    flat = np.where(human["obs_state"] >= 0, human["obs_state"], ds.meta.n_states)
    assert (episode.observations["human"][:-1] == flat).all()
    assert (episode.infos["occluded"]["human"][:-1] == human["occluded"].to_numpy(bool)).all()
    # Each agent's own step counts once: its reward where it decides, summed over the team.
    total = 0.0
    for agent in ds.meta.agents:
        decides = episode.infos["decides"][agent][:-1]
        rows = ds.steps[(ds.steps["agent"] == agent) & (ds.steps["stamp_ns"] >= joined[agent]["stamp_ns"].min())]
        assert decides.sum() == len(rows)
        seen = (rows["obs_state"] >= 0) & (rows["obs_action"] >= 0)
        total += _true_reward(agent)[rows["obs_state"][seen], rows["obs_action"][seen]].sum()
    assert np.isclose(episode.rewards.sum(), total)


def test_hf_round_trips_with_class_labels(extracted, tmp_path):
    datasets = pytest.importorskip("datasets")
    ds = TrajectoryDataset.read(extracted)
    assert _export(extracted, "--format", "hf", "--out", tmp_path / "h") == 0
    loaded = datasets.load_from_disk(str(tmp_path / "h"))
    assert len(loaded) == len(ds.steps) and set(loaded.unique("episode")) == set(ds.steps["episode"])
    features = loaded.features
    for f in ds.meta.state_factors:
        assert features[f"obs_{f.name}"].names == list(f.values) == features[f"gt_{f.name}"].names
    assert features["obs_action"].names == list(ds.meta.action_names)
    table = loaded.to_pandas()
    steps = ds.steps.sort_values(["episode", "agent", "t"], key=lambda c: c.map({"robot": 0, "human": 1})
                                 if c.name == "agent" else c).reset_index(drop=True)
    assert (table["occluded"] == steps["occluded"]).all() and table["occluded"].sum() == ds.counts()["occluded_steps"]
    agents = [features["agent"].int2str(int(a)) for a in table["agent"]]
    assert agents == steps["agent"].tolist()
    actions = [features["obs_action"].int2str(int(a)) if a >= 0 else None for a in table["obs_action"]]
    assert actions == [ds.meta.action_names[a] if a >= 0 else None for a in steps["obs_action"]]
    # Factor names of the seen steps spell the dataset's state names.
    for k in np.flatnonzero(~steps["occluded"].to_numpy())[:20]:
        parts = [f"{f.name}={features[f'obs_{f.name}'].int2str(int(table[f'obs_{f.name}'][k]))}"
                 for f in ds.meta.state_factors]
        assert "(" + ", ".join(parts) + ")" == ds.meta.state_name(int(steps["obs_state"][k]))
    assert (table.loc[table["occluded"], "obs_onion"] == -1).all()
    doc = json.loads((tmp_path / "h" / "hrcdata.json").read_text())
    assert doc["counts"]["steps"] == len(ds.steps) and doc["rewards"]["known"]


def test_import_datasets_is_the_library_and_hrcdata_datasets_the_format():
    datasets = pytest.importorskip("datasets")
    import hrcdata.datasets

    assert hasattr(datasets, "load_from_disk") and "site-packages" in datasets.__file__
    assert Path(hrcdata.datasets.__file__).parent == ROOT / "datasets"
    # Where the root is on sys.path (python -c run there), the export still finds the library.
    code = ("from hrcdata.datasets.exports.to_hf import hf_datasets; import sys; "
            "print(hf_datasets().__file__, sys.modules['hrcdata.datasets'].__file__)")
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    library, ours = run.stdout.split()
    assert "site-packages" in library and Path(ours).parent == ROOT / "datasets"


def _imitation_python() -> Path | None:
    given = os.environ.get("HRCDATA_IMITATION_PYTHON")
    python = Path(given) if given else ROOT / ".venv" / "imitation" / "bin" / "python"
    return python if python.exists() else None


BC_CHECK = """
import json, sys
import numpy as np
from gymnasium import spaces
from imitation.algorithms import bc
from imitation.data import rollout, serialize

out = sys.argv[1]
doc = json.load(open(f"{out}/hrcdata.json"))
observation = spaces.MultiDiscrete(doc["spaces"]["observation"]["nvec"])
action = spaces.Discrete(doc["spaces"]["action"]["n"])
report = {}
for agent in doc["agents"]:
    trajectories = serialize.load(f"{out}/{agent}")
    report[agent] = {"episodes": len(trajectories), "steps": int(sum(len(t) for t in trajectories)),
                     "occluded": int(sum(i["occluded"] for t in trajectories for i in t.infos)),
                     "actions": [int(a) for t in trajectories for a in t.acts],
                     "rewards": float(sum(t.rews.sum() for t in trajectories))}
    learner = bc.BC(observation_space=observation, action_space=action, demonstrations=rollout.flatten_trajectories(
        list(trajectories)), rng=np.random.default_rng(0), batch_size=2)
    learner.train(n_epochs=1)
    report[agent]["trained"] = True
print(json.dumps(report))
"""


def test_imitation_round_trips_and_trains_bc(extracted, tmp_path):
    python = _imitation_python()
    if python is None:
        pytest.skip("imitation's own environment is missing: bash tools/setup.sh --extras imitation")
    ds = TrajectoryDataset.read(extracted)
    assert _export(extracted, "--format", "imitation", "--out", tmp_path / "i") == 0
    run = subprocess.run([str(python), "-I", "-c", BC_CHECK, str(tmp_path / "i")], capture_output=True, text=True,
                         cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]
    report = json.loads(run.stdout.strip().splitlines()[-1])
    for agent in ds.meta.agents:
        rows = ds.steps[ds.steps["agent"] == agent].sort_values(["episode", "t"])
        got = report[agent]
        assert got["trained"] and got["episodes"] == rows["episode"].nunique() and got["steps"] == len(rows)
        assert got["occluded"] == int(rows["occluded"].sum())
        assert got["actions"] == [a if a >= 0 else ds.meta.n_actions for a in rows["obs_action"]]
        seen = (rows["obs_state"] >= 0) & (rows["obs_action"] >= 0)
        R = _true_reward(agent)
        assert np.isclose(got["rewards"], R[rows["obs_state"][seen], rows["obs_action"][seen]].sum(), atol=1e-4)


# ----------------------------------------------------------------------------- bad input
def _one_line_error(capsys, code: int, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and err.startswith("hrcdata: error:"), err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.fixture(scope="module")
def expert(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("expert") / "ds"
    assert main(["expert", "sorting-team", "--episodes", "2", "--steps", "6", "--occlusion", "0.3",
                 "--out", str(path)]) == 0
    return path


def test_bad_input_is_one_line_and_writes_nothing(expert, tmp_path, capsys, monkeypatch):
    pytest.importorskip("minari")  # the agent is checked once the format's extra is known to be there
    out = tmp_path / "x"
    _one_line_error(capsys, _export(expert, "--format", "lerobot", "--out", out), "'lerobot'", "minari, imitation, hf")
    _one_line_error(capsys, _export(expert, "--format", "minari", "--agent", "cat", "--out", out),
                    "'cat'", "robot, human", "team")
    _one_line_error(capsys, _export(tmp_path / "nothing", "--format", "hf", "--out", out), "not a dataset folder")
    assert not out.exists()
    monkeypatch.setitem(sys.modules, "minari", None)  # as if the extra were not installed
    _one_line_error(capsys, _export(expert, "--format", "minari", "--out", out), "hrcdata[export]")
    monkeypatch.setitem(sys.modules, "datasets", None)
    _one_line_error(capsys, _export(expert, "--format", "hf", "--out", out), "hrcdata[export]")
    monkeypatch.setenv("HRCDATA_IMITATION_PYTHON", str(tmp_path / "no-python"))
    _one_line_error(capsys, _export(expert, "--format", "imitation", "--out", out), "setup.sh --extras imitation")
    assert not out.exists() and not list(tmp_path.glob(".x*"))


def test_an_existing_out_is_refused_unless_overwrite(expert, tmp_path, capsys):
    pytest.importorskip("datasets")
    out = tmp_path / "h"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    _one_line_error(capsys, _export(expert, "--format", "hf", "--out", out), "already exists", "--overwrite")
    assert (out / "keep.txt").read_text() == "mine"
    _one_line_error(capsys, _export(expert, "--format", "hf", "--out", expert / "inner"), "lies inside the input")
    assert _export(expert, "--format", "hf", "--out", out, "--overwrite") == 0
    assert not (out / "keep.txt").exists() and (out / "hrcdata.json").exists()


def test_a_domain_without_true_rewards_exports_zeros_and_says_so(tmp_path, monkeypatch):
    minari = pytest.importorskip("minari")
    path = tmp_path / "ff"
    assert main(["expert", "firefighting-open", "--episodes", "2", "--out", str(path)]) == 0
    ds = TrajectoryDataset.read(path)
    assert ds.steps["absent"].any()
    assert _export(path, "--format", "minari", "--agent", ds.meta.agents[0], "--out", tmp_path / "m") == 0
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "m"))
    loaded = minari.load_dataset(f"hrcdata/firefighting-open/{ds.meta.agents[0]}-v0")
    doc = loaded.storage.metadata["hrcdata"]
    assert not doc["rewards"]["known"] and "every reward is 0" in doc["rewards"]["source"]
    episodes = list(loaded.iterate_episodes())
    assert all((e.rewards == 0).all() for e in episodes)
    # An absent agent is flagged absent, not occluded, and seen as the not-seen value.
    rows = ds.steps[ds.steps["agent"] == ds.meta.agents[0]]
    absent = np.concatenate([e.infos["absent"][:-1] for e in episodes])
    assert absent.sum() == rows["absent"].sum() and doc["counts"]["absent_steps"] == rows["absent"].sum()


def test_an_agent_without_steps_is_refused_by_name_and_left_out_by_default(tmp_path, capsys):
    datasets = pytest.importorskip("datasets")
    from hrcdata.irl.domains import get_domain

    meta = get_domain("sorting-team").dataset_meta()
    ds = TrajectoryDataset.from_arrays(meta, [{"obs_state": [12, 13], "obs_action": [1, -1]}], agent="robot")
    path = ds.write(tmp_path / "ds")
    _one_line_error(capsys, _export(path, "--format", "hf", "--agent", "human", "--out", tmp_path / "h"), "no steps")
    assert _export(path, "--format", "hf", "--out", tmp_path / "h") == 0
    loaded = datasets.load_from_disk(str(tmp_path / "h"))
    assert loaded.features["agent"].names == ["robot"] and loaded["obs_action"] == [1, -1]
    # An action not seen in a seen state earns no reward.
    assert loaded["reward"][1] == 0.0


def test_the_export_code_imports_no_format_library_unless_asked():
    code = ("import sys; import hrcdata.datasets.exports, hrcdata.datasets.exports.episodes, hrcdata.cli.export; "
            "print(sorted(m for m in ('minari', 'datasets', 'imitation', 'h5py') if m in sys.modules))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT.parent)
    assert run.stdout.strip().splitlines()[-1] == "[]"
