"""`hrcdata calibrate`: camera calibration.

    hrcdata calibrate hand-eye poses.json --out calib.yaml --camera cam_robot
    hrcdata calibrate hand-eye calib/calibration_0_000.mcap --out calib.yaml

Runs every OpenCV hand-eye solver on the pose pairs (a pose file's, or those found
in a calibration recording), prints each one's residuals, and writes the best
(lowest left-out residual) into the calibration YAML (DESIGN.md, "Calibration
files"). A pose file calibrates one camera, a recording every camera that saw the
board; `--update` adds to an existing calibration file.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import click

from hrcdata.errors import BadInputError


@click.group()
def calibrate():
    """Calibrate cameras (hand-eye)."""


def is_recording(path: Path) -> bool:
    """A recording (an MCAP or ROS 1 bag file, or a rosbag2 folder) rather than a pose file."""
    return path.is_dir() or path.suffix.lower() in (".mcap", ".bag")


def board_target(setup: str, squares, square_m, marker_m, dictionary):
    """The ChArUco board of the options; each one left out is the simulated board's for
    that set-up (hrcdata.sim.cells.calibration.BOARDS)."""
    from hrcdata.calibration.charuco import CharucoTarget
    from hrcdata.sim.cells.calibration.config import BOARDS

    board = BOARDS[setup]
    try:
        return CharucoTarget(*(squares or (board.squares_x, board.squares_y)), square_m or board.square_m,
                             marker_m or board.marker_m, dictionary or board.dictionary)
    except ValueError as err:
        raise BadInputError(f"--board-*: {err}") from None


def _print_results(data, solution, echo) -> None:
    echo(f"{data.source}: {data.setup}, {len(data.pairs)} pose pairs")
    echo(f"  {'method':<18} {'rot rms deg':>11} {'trans rms mm':>12} {'reproj rms mrad':>15} {'left-out mrad':>13}")
    for r in solution.results:
        s = r.residuals
        echo(f"  {r.method:<18} {s.rotation_rms_deg:>11.4f} {s.translation_rms_m * 1e3:>12.3f} "
             f"{s.reprojection_rms_mrad:>15.4f} {s.loo_reprojection_rms_mrad:>13.4f}")
    for method, why in solution.skipped.items():
        echo(f"  {method:<18} skipped: {why}")


def _chosen(solution, method: str, source: str):
    chosen = solution.best if method == "best" else next((r for r in solution.results if r.method == method), None)
    if chosen is None:
        raise BadInputError(f"{source}: method {method} failed on these pose pairs; use --method best")
    return chosen


@calibrate.command("hand-eye")
@click.argument("input_path", metavar="INPUT", type=click.Path(path_type=Path))
@click.option("--out", "out_path", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Calibration YAML to write.")
@click.option("--camera", "cameras", multiple=True,
              help="Pose file: the name of the camera it calibrates [default: camera]. Recording: calibrate only "
                   "this camera (repeatable) [default: every camera that saw the board].")
@click.option("--base-frame", default="panda_link0", show_default=True, help="The robot base frame the poses are in.")
@click.option("--gripper-frame", default="panda_hand", show_default=True,
              help="Frame the poses call gripper (kept for eye-in-hand cameras).")
@click.option("--setup", type=click.Choice(["eye-to-hand", "eye-in-hand"]), default=None,
              help="Recording: the set-up of every camera [default: from /tf_static, per camera].")
@click.option("--board-squares", nargs=2, type=int, default=None, metavar="X Y",
              help="Recording: squares across and down the ChArUco board [default: the simulated board's].")
@click.option("--board-square", type=float, default=None, help="Recording: square size in metres.")
@click.option("--board-marker", type=float, default=None, help="Recording: marker size in metres.")
@click.option("--board-dictionary", default=None, help="Recording: aruco dictionary, e.g. DICT_4X4_50.")
@click.option("--max-reprojection", type=float, default=1.5, show_default=True,
              help="Recording: reject a board pose that reprojects worse than this (px RMS).")
@click.option("--board-size", nargs=2, type=float, default=(0.21, 0.15), show_default=True,
              help="Pose file: width and height of the board in metres (where the residual points lie).")
@click.option("--method", type=click.Choice(["best", "tsai", "park", "horaud", "andreff", "daniilidis",
                                             "robot_world_shah", "robot_world_li", "refined"]),
              default="best", show_default=True, help="Solver to keep; best = lowest left-out residual.")
@click.option("--overwrite", is_flag=True, help="Replace an existing OUT.")
@click.option("--update", is_flag=True, help="Add or replace these cameras in an existing OUT (same base frame).")
@click.option("--quiet", is_flag=True, help="Print nothing but errors.")
def hand_eye(input_path, out_path, cameras, base_frame, gripper_frame, setup, board_squares, board_square,
             board_marker, board_dictionary, max_reprojection, board_size, method, overwrite, update, quiet):
    """Hand-eye calibration from INPUT: a pose file, or a calibration recording.

    A pose file calibrates one camera (--camera). A recording (`hrcdata record
    calibration`, or a real rig's bag with /tf, /tf_static and the camera topics):
    the board is detected in every still frame of each camera (the gripper's /tf
    unchanged since the frame before), its pose found by solvePnP with the camera_info
    K and D, and T_base_gripper taken from /tf at the image stamp; every camera that
    saw the board in 3 or more poses goes into the one YAML, with its camera_info.

    Every method runs (the OpenCV hand-eye and robot-world solvers, and "refined",
    which polishes the best of them on the board points' reprojection); methods that
    fail or answer nonsense are skipped with a note, and the best is the lowest
    reprojection RMS of each pair left out. Eye-to-hand writes T_base_camera,
    eye-in-hand T_gripper_camera, with the method and its residuals.
    """
    from hrcdata.calibration.files import Calibration, read_calibration, write_calibration
    from hrcdata.outputs import claim_output

    echo = (lambda *a, **k: None) if quiet else click.echo
    if overwrite and update:
        raise BadInputError("--overwrite and --update exclude each other: replace the file, or add a camera to it")
    # --update rewrites OUT with this run's cameras added, so it may exist.
    with claim_output(out_path, kind="file", inputs=[input_path], overwrite=overwrite or update) as out:
        existing = {}
        if update and out.exists():
            previous = read_calibration(out)
            if previous.base_frame != base_frame:
                raise BadInputError(f"{out_path}: its base frame is {previous.base_frame!r}, not {base_frame!r}; "
                                    "pass --base-frame to match, or write another file")
            existing = dict(previous.cameras)
        if is_recording(input_path):
            calibrated = _from_recording(input_path, cameras, base_frame, gripper_frame, setup,
                                         (board_squares, board_square, board_marker, board_dictionary),
                                         max_reprojection, method, echo)
        else:
            calibrated = _from_pose_file(input_path, cameras, gripper_frame, board_size, method, existing, echo)
        write_calibration(out, Calibration(base_frame, {**existing, **calibrated}))
    echo(f"wrote {out_path}: " + ", ".join(f"{n} ({c.method})" for n, c in calibrated.items()))


def _from_pose_file(path: Path, cameras, gripper_frame, board_size, method, existing, echo):
    """{camera: CameraCalibration} of a pose file (one camera)."""
    from hrcdata.calibration.files import CameraCalibration, read_pose_file
    from hrcdata.calibration.handeye import calibrate_hand_eye

    if len(cameras) > 1:
        raise BadInputError("a pose file calibrates one camera: pass --camera once")
    data = dataclasses.replace(read_pose_file(path), target_size_m=tuple(board_size))
    solution = calibrate_hand_eye(data)
    _print_results(data, solution, echo)
    name = cameras[0] if cameras else "camera"
    chosen = _chosen(solution, method, data.source)
    # Intrinsics calibrated earlier for this camera stay with it.
    known = existing[name].intrinsics if name in existing else None
    return {name: CameraCalibration(data.setup, chosen.T_camera, chosen.method, chosen.residuals.as_dict(),
                                    intrinsics=known, gripper_frame=gripper_frame if data.setup == "eye-in-hand" else None)}


def _from_recording(path: Path, cameras, base_frame, gripper_frame, setup, board, max_reprojection, method, echo):
    """camera -> CameraCalibration for every camera of the recording that can be calibrated."""
    from hrcdata.calibration.files import CameraCalibration
    from hrcdata.calibration.handeye import calibrate_hand_eye
    from hrcdata.calibration.recorded import hand_eye_data_from_recording, recording_setups

    setups = set(recording_setups(path, base_frame, gripper_frame).values()) if setup is None else {setup}
    if len(setups) > 1 and not all(board):
        raise BadInputError(f"{path}: it has eye-to-hand and eye-in-hand cameras; pass --setup or the --board-* "
                            "options of the board they saw")
    target = board_target(setup or setups.pop(), *board)
    found = hand_eye_data_from_recording(path, target, base_frame=base_frame, gripper_frame=gripper_frame,
                                         cameras=tuple(cameras) or None, setup=setup,
                                         max_reprojection_px=max_reprojection)
    echo(f"{path}: {found.stations} still poses ({found.still_frames} frames); board {target.squares_x}x"
         f"{target.squares_y}, {target.square_m * 100:g} cm squares, {target.dictionary}")
    out, problems = {}, []
    for name, cam in found.cameras.items():
        if cam.data is None:
            problems.append(f"{name}: {cam.note}")
            echo(f"  {name}: not calibrated: {cam.note}")
            continue
        echo(f"  {name}: board pose in {cam.stations_seen} still poses ({cam.rejected} rejected)")
        try:
            solution = calibrate_hand_eye(cam.data)
        except BadInputError as err:
            problems.append(f"{name}: {err}")
            echo(f"  {name}: not calibrated: {err}")
            continue
        _print_results(cam.data, solution, echo)
        chosen = _chosen(solution, method, cam.data.source)
        out[name] = CameraCalibration(cam.setup, chosen.T_camera, chosen.method, chosen.residuals.as_dict(),
                                      intrinsics=cam.intrinsics,
                                      gripper_frame=gripper_frame if cam.setup == "eye-in-hand" else None)
    if not out:
        raise BadInputError(f"{path}: no camera could be calibrated ({'; '.join(problems)})")
    return out
