"""`hrcdata record assembly` -> `hrcdata extract` end to end: a short fast-played episode
of the task1 table (320x240, the robot's first placing, its call, the human walking in
and the first screwing), extracted with nothing but the recording (its rig picks the
task), and the dataset held against the recording's ground truth: the assembly-open
domain, format 2, the team id, the human's absent rows before it is called, the labels
of the steps. Bad input: a recording without its tag layout, another task's rig."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from hrcdata.cli import main

FAST = ["--width", "320", "--height", "240", "--robot-step-s", "0.8", "--human-step-s", "0.7",
        "--human-walk-speed-m-s", "2.5", "--order", "task1", "--lighting-variation", "0.3", "--quiet"]
SECONDS = 7.2  # ChooseTask, Pick, Place, ChooseTask, CallAgent, two screwing steps with the human, ChooseTask, Pick


@pytest.fixture(scope="module")
def extracted(tmp_path_factory):
    root = tmp_path_factory.mktemp("assembly_extract")
    assert main(["record", "assembly", "--seconds", str(SECONDS), "--seed", "41", "--out", str(root / "rec"),
                 *FAST]) == 0
    path = root / "rec" / "assembly_41_000.mcap"
    assert main(["extract", str(path), "--out", str(root / "ds"), "--quiet"]) == 0
    return path, root / "ds"


def _truth(path):
    from hrcdata.recording import Recording

    with Recording(path) as rec:
        return {g.stamp_ns: g.data for g in rec.groundtruth(["agents"])}


def test_the_dataset_is_assembly_open_with_team_ids_and_absent_rows(extracted):
    from hrcdata.datasets.trajectories import TrajectoryDataset

    path, out = extracted
    doc = json.loads((out / "dataset.json").read_text())
    assert doc["domain"] == "assembly-open" and doc["format"] == "hrcdata.trajectories/2"
    # extract's default labeler (sanet, the sorting task's) is not the assembly task's: its rules, said so.
    assert "labelled by its rules" in doc["provenance"]["recordings"][0]["note"]
    steps = pd.read_parquet(out / "steps.parquet")
    robot, human = steps[steps.agent == "robot"], steps[steps.agent == "human"]
    assert len(robot) == len(human) >= 8          # one row per joint step for each agent
    assert not robot["absent"].any() and set(robot["team"]) == {1, 3}
    # The human is out until called: absent (not occluded), with no state or action.
    first_in = int(np.flatnonzero(~human["absent"].to_numpy())[0])
    assert first_in >= 4 and human["absent"].to_numpy()[:first_in].all()
    gone = human[human["absent"]]
    assert (gone["obs_state"] == -1).all() and (gone["obs_action"] == -1).all() and not gone["occluded"].any()
    # The team id says who is in: 3 exactly where the human's row is present.
    assert ((robot["team"].to_numpy() == 3) == ~human["absent"].to_numpy()).all()
    TrajectoryDataset.read(out)  # reads back as a format-2 dataset


def test_labels_and_team_match_the_truth_of_each_step(extracted):
    path, out = extracted
    truth = _truth(path)
    steps = pd.read_parquet(out / "steps.parquet")
    robot, human = steps[steps.agent == "robot"], steps[steps.agent == "human"]
    # The team id of each joint step against whether the human was in the team at its middle frame.
    in_team = np.array([truth[s]["human"]["in_team"] for s in human["stamp_ns"]])
    assert np.mean((robot["team"].to_numpy() == 3) == in_team) >= 0.9
    assert np.mean(human["absent"].to_numpy() == ~in_team) >= 0.9
    for agent, rows in (("robot", robot), ("human", human[~human["absent"]])):
        true_state = np.array([truth[s][agent]["state_index"] for s in rows["stamp_ns"]])
        true_action = np.array([truth[s][agent]["action_index"] for s in rows["stamp_ns"]])
        seen = rows["obs_state"].to_numpy() >= 0
        assert seen[:-1].mean() >= 0.8, agent   # (a last step the recording's end cuts short is unseen)
        assert np.mean(rows["obs_state"].to_numpy()[seen] == true_state[seen]) >= 0.8, agent
        assert np.mean(rows["obs_action"].to_numpy()[seen] == true_action[seen]) >= 0.8, agent
        # The dataset's gt columns are the truth of the same middle frames.
        assert (rows["gt_state"].to_numpy(dtype=float) == true_state).all()
    # The human's first steps in the team: called for the screwing, it screws.
    first = human[~human["absent"]].iloc[0]
    assert first["obs_action"] == 4 and first["gt_action"] == 4   # ScrewIn


def _copy_without_tags(src, dst):
    """The recording with every record but the tag layout's metadata."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    from hrcdata.rigs.spec import TAGS_RECORD

    with open(src, "rb") as f_in, open(dst, "wb") as f_out:
        reader = make_reader(f_in)
        writer = Writer(f_out)
        writer.start(profile="ros2", library="test")
        schemas, channels = {}, {}
        for schema, channel, message in reader.iter_messages():
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                               schemas[schema.id], channel.metadata)
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        for record in reader.iter_metadata():
            if record.name != TAGS_RECORD:
                writer.add_metadata(record.name, record.metadata)
        writer.finish()


def test_a_recording_without_its_tag_layout_is_one_line(extracted, tmp_path, capsys):
    path, _ = extracted
    bare = tmp_path / "no_tags.mcap"
    _copy_without_tags(path, bare)
    assert main(["extract", str(bare), "--out", str(tmp_path / "ds"), "--quiet"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert any("hrcdata.tags" in line and "tag layout" in line for line in err), err
    assert not (tmp_path / "ds").exists()


def test_another_tasks_rig_is_refused_in_one_line(extracted):
    from hrcdata.errors import BadInputError
    from hrcdata.labelers import task_labelling
    from hrcdata.perception.assembly import AssemblyPerception
    from hrcdata.recording import Recording
    from hrcdata.rigs.resolve import RigChoice, default_rig, resolve_rig
    from hrcdata.tasks import task_spec

    path, _ = extracted
    assembly = task_labelling("assembly")
    with pytest.raises(BadInputError, match="cannot label the sorting task"):
        assembly.make_labeler("rules", task_spec("sorting"))
    sorting_rig = default_rig("sorting")
    with Recording(path) as rec:
        # Extraction's own rig resolution refuses the sorting rig for this recording (its cameras) ...
        with pytest.raises(BadInputError, match="no camera 'cam_human' in the recording"):
            resolve_rig(rec, RigChoice(rig_file=str(task_spec("sorting").default_rig), task="sorting"))
        # ... and the assembly stages refuse another task's rig whatever its cameras.
        with pytest.raises(BadInputError, match="a sorting recording, not one of the assembly task") as err:
            AssemblyPerception(task_spec("assembly")).scene_frames(rec, sorting_rig)
        assert "\n" not in str(err.value)
        with pytest.raises(BadInputError, match="cannot label the sorting task"):
            assembly.make_labeler("rules").label(rec, [object()], sorting_rig)


def test_odec_airl_trains_on_the_extracted_dataset(extracted, tmp_path):
    """The dataset extract writes is what `train odec-airl` takes (issue 31 s. 2): its
    model folder's policy rows are the (team, state) pairs the extracted steps visit."""
    _, out = extracted
    model = tmp_path / "odec"
    assert main(["train", "odec-airl", str(out), "--out", str(model), "--iterations", "1", "--quiet"]) == 0
    doc = json.loads((model / "model.json").read_text())
    assert doc["domain"] == "assembly-open" and doc["demonstrations"]["absent_agent_steps"] > 0
    steps = pd.read_parquet(out / "steps.parquet")
    for agent in ("robot", "human"):
        seen = steps[(steps.agent == agent) & ~steps["absent"] & (steps.obs_state >= 0)]
        table = pd.read_csv(model / f"policy_{agent}.csv")
        assert set(zip(table.team, table.state)) == set(zip(seen.team, seen.obs_state))
