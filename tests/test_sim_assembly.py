"""The assembly cell: tagged parts whose textures put each tag where the layout says,
tags OpenCV detects in the cell's renders at its default resolution, the rig file, the
human called in and out, and the ground truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hrcdata.sim.cells.assembly.config import (FACE_AXES, FACES, GOAL_POSES, PARTS, AssemblyCellConfig, assembly_rig,
                                               tag_corners, tag_ids, tag_layout)
from hrcdata.sim.cells.assembly.parts import part_mesh, part_texture, tag_dictionary


def _uv_of(part, regions, atlas_size, point) -> np.ndarray:
    """Atlas pixel (OpenCV coordinates) of a point on a part's surface, through the mesh's UVs."""
    mesh = part_mesh(part, regions, atlas_size)
    W, H = atlas_size
    # The face whose plane holds the point; its four vertices are affine in (right, down).
    for f, face in enumerate(FACES):
        n = np.asarray(FACE_AXES[face][0], float)
        v = mesh.vertices[4 * f:4 * f + 4]
        if abs((point - v[0]) @ n) < 1e-9:
            uv = mesh.visual.uv[4 * f:4 * f + 4]
            r, d = v[1] - v[0], v[3] - v[0]
            a, b = (point - v[0]) @ r / (r @ r), (point - v[0]) @ d / (d @ d)
            t = uv[0] + a * (uv[1] - uv[0]) + b * (uv[3] - uv[0])
            return np.array([t[0] * W, (1 - t[1]) * H]) - 0.5
    raise AssertionError(f"{point} lies on no face of {part.name}")


def test_every_tag_is_drawn_where_the_layout_puts_its_corners():
    # Detected in the flat texture, each tag's corners must be the layout's 3D corners
    # mapped through the mesh's UVs: catches a mirrored face, a turned tag, a swapped corner.
    detector = cv2.aruco.ArucoDetector(tag_dictionary())
    ids = tag_ids()
    for part in PARTS:
        atlas, regions = part_texture(part, np.random.default_rng(0))
        size = (atlas.shape[1], atlas.shape[0])
        # Upscaled so that the contour corners sit on the printed edges to a fraction of a texel.
        # (and padded: aruco skips a marker that touches the image's border, as the side faces' do)
        big = cv2.copyMakeBorder(cv2.resize(atlas, None, fx=4, fy=4, interpolation=cv2.INTER_NEAREST),
                                 16, 16, 16, 16, cv2.BORDER_CONSTANT, value=(128, 128, 128))
        corners, found, _ = detector.detectMarkers(cv2.cvtColor(big, cv2.COLOR_RGB2GRAY))
        found = {int(i): (np.asarray(c).reshape(4, 2) - 16 + 0.5) / 4 - 0.5 for i, c in zip(np.ravel(found), corners)}
        for k, tag in enumerate(part.tags):
            tag_id = ids[(part.name, k)]
            assert tag_id in found, f"{part.name} tag {tag_id} ({tag.face}) not detected in its texture"
            expected = np.array([_uv_of(part, regions, size, p) for p in tag_corners(part, tag)])
            assert np.abs(found[tag_id] - expected).max() < 0.6, (part.name, tag_id, found[tag_id], expected)


def test_tag_ids_are_distinct_per_part_and_face():
    layout = tag_layout()
    seen = [int(i) for tags in layout["parts"].values() for i in tags]
    assert len(seen) == len(set(seen)) and layout["completion_tag"] not in seen
    assert set(layout["parts"]) == {p.name for p in PARTS}


def test_rig_file_is_the_cells_rig():
    from hrcdata.rigs import load_rig
    from hrcdata.rigs.spec import rig_from_dict
    from hrcdata.tasks import task_spec

    spec = task_spec("assembly")
    on_disk = load_rig(spec.default_rig)
    assert on_disk == rig_from_dict(assembly_rig(AssemblyCellConfig()).to_dict(), "the cell")
    assert set(on_disk.cameras) == {"cam_front", "cam_side", "cam_overhead"}


@pytest.fixture(scope="module")
def default_frame():
    from hrcdata.sim.cells.assembly.cell import AssemblyCell

    with AssemblyCell(AssemblyCellConfig(), seed=11) as cell:
        for name in ("support_1", "leg_1"):
            cell.set_part_pose(name, GOAL_POSES[name], "placed")
        yield cell, cell.step()


def test_opencv_detects_the_part_tags_in_the_default_renders(default_frame):
    cell, tick = default_frame
    assert cell.config.width == 640 and cell.config.height == 480
    owner = {int(i): part for part, tags in cell.tag_layout()["parts"].items() for i in tags}
    detector = cv2.aruco.ArucoDetector(tag_dictionary())   # OpenCV's defaults
    parts_seen = {}
    for name, frame in tick.cameras.items():
        _, ids, _ = detector.detectMarkers(cv2.cvtColor(frame.color, cv2.COLOR_RGB2GRAY))
        ids = [] if ids is None else [int(i) for i in ids.ravel()]
        assert all(i in owner for i in ids), f"{name}: read a tag id no part carries: {ids}"
        parts_seen[name] = {owner[i] for i in ids}
    assert parts_seen["cam_front"] == {p.name for p in PARTS}, parts_seen
    assert sum(len(s) for s in parts_seen.values()) >= 10, parts_seen


def test_ground_truth_of_parts_team_and_cameras(default_frame):
    cell, tick = default_frame
    truth = tick.groundtruth
    parts = {p["id"]: p for p in truth["parts"]}
    assert parts["base"]["state"] == "fixed" and parts["support_1"]["state"] == "placed"
    assert parts["support_2"]["state"] == "in_stock"
    for name, p in parts.items():
        position, q = cell.pb.getBasePositionAndOrientation(cell.parts[name].uid)
        assert np.allclose(position, p["position"], atol=1e-6) and np.allclose(p["T_world_part"], cell.T_world_part(name))
    team = truth["team"]
    assert team["members"] == ["robot"] and team["team_id"] == 1 and team["human_presence"] == "outside"
    assert not team["lamp_on"] and "task" not in truth   # no driver: nothing says the task's state
    front = {o["id"]: o for o in truth["cameras"]["cam_front"]["objects"]}
    assert set(front) == set(parts) and all(o["visible"] for o in front.values())
    assert len(truth["screws"]) == 8 and {s["state"] for s in truth["screws"]} == {"in_tray"}


def test_the_human_is_called_in_and_walks_out_again():
    from hrcdata.sim.cells.assembly.cell import AssemblyCell
    from hrcdata.sim.cells.assembly.config import HUMAN_WAIT, HUMAN_WORK

    with AssemblyCell(AssemblyCellConfig(width=64, height=48, cameras="cam_front"), seed=0) as cell:
        assert cell.team == ("robot",)
        cell.call_human()
        seen = []
        for _ in range(30):
            cell._advance()
            seen.append(cell.presence)
        assert "walking_in" in seen and seen[-1] == "present" and cell.team == ("robot", "human")
        assert np.allclose(cell.human.position, HUMAN_WORK)
        assert cell.task_truth()["team"]["lamp_on"]
        cell.dismiss_human()
        assert cell.team == ("robot",)
        for _ in range(30):
            cell._advance()
        assert cell.presence == "outside" and np.allclose(cell.human.position, HUMAN_WAIT)


def test_bad_config_is_one_line():
    from hrcdata.errors import BadInputError

    with pytest.raises(BadInputError, match="cameras must be all or a comma list"):
        AssemblyCellConfig(cameras="cam_nowhere")


def test_the_human_places_in_parallel_and_puts_the_part_back_when_called():
    # Order 4 of valid_orders: after the first screwing the human takes a leg in parallel,
    # is called for the next screwing with it in hand, puts it back (ResetTask) and screws.
    from hrcdata.sim.cells.assembly.cell import AssemblyCell
    from hrcdata.sim.cells.assembly.expert import TaskDriver
    from hrcdata.tasks import assembly as A

    config = AssemblyCellConfig(width=16, height=12, cameras="cam_front", robot_step_s=0.3, human_step_s=0.3,
                                human_walk_speed_m_s=2.5)
    with AssemblyCell(config, seed=2) as cell:
        order = A.valid_orders()[4]
        cell.driver = TaskDriver(cell, order=order)
        start = {name: part.T_start.copy() for name, part in cell.parts.items()}
        seen, actions, after_reset = set(), [], None
        for tick in cell.run(12.0):
            truth = tick.groundtruth
            human = truth["agents"]["human"]
            if human["decision"]:
                if actions and actions[-1] == "ResetTask" and after_reset is None:
                    after_reset = {p["id"]: p for p in truth["parts"]}["leg_1"]
                actions.append(human["action"])
            seen |= {(p["id"], p["state"]) for p in truth["parts"]}
        assert "ResetTask" in actions and actions.count("Place") >= 1
        assert ("leg_1", "held_by_human") in seen
        # The leg the human held went back exactly where it had started.
        assert after_reset["state"] == "in_stock" and np.allclose(after_reset["T_world_part"], start["leg_1"])
        assert truth["task"]["finished"] and truth["team"]["members"] == ["robot"]
        assert {p["id"]: p["state"] for p in truth["parts"]} == {"base": "fixed", **{
            name: "screwed" for name in ("support_1", "support_2", "leg_1", "leg_2")}}
