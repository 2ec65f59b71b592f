"""`hrcdata calibrate`: camera calibration.

    hrcdata calibrate hand-eye poses.json --out calib.yaml --camera cam_robot

Runs every OpenCV hand-eye solver on the pose pairs, prints each one's residuals,
and writes the best (lowest loop residual) into the calibration YAML (DESIGN.md,
"Calibration files"). A pose file calibrates one camera; `--update` adds it to an
existing calibration file, so several cameras share one file.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import click

from hrcdata.errors import BadInputError


@click.group()
def calibrate():
    """Calibrate cameras (hand-eye)."""


def load_hand_eye_input(path: Path):
    """HandEyeData from INPUT. Today a pose file (JSON); a calibration recording
    (MCAP) will come through `hrcdata.calibration.extrinsics.hand_eye_data_from_views`."""
    from hrcdata.calibration.files import read_pose_file

    if path.is_dir() or path.suffix.lower() == ".mcap":
        raise BadInputError(f"{path}: calibrating from a recording is not supported yet; pass a pose file "
                            '(JSON: {"setup": ..., "pairs": [{"T_base_gripper": 4x4, "T_camera_target": 4x4}, ...]})')
    return read_pose_file(path)


@calibrate.command("hand-eye")
@click.argument("input_path", metavar="INPUT", type=click.Path(path_type=Path))
@click.option("--out", "out_path", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Calibration YAML to write.")
@click.option("--camera", default="camera", show_default=True, help="Name of the camera this pose file calibrates.")
@click.option("--base-frame", default="panda_link0", show_default=True, help="The robot base frame the poses are in.")
@click.option("--gripper-frame", default="panda_hand", show_default=True,
              help="Frame the poses call gripper (kept for eye-in-hand cameras).")
@click.option("--board-size", nargs=2, type=float, default=(0.21, 0.15), show_default=True,
              help="Width and height of the board in metres (where the residual points lie).")
@click.option("--method", type=click.Choice(["best", "tsai", "park", "horaud", "andreff", "daniilidis",
                                             "robot_world_shah", "robot_world_li", "refined"]),
              default="best", show_default=True, help="Solver to keep; best = lowest loop residual.")
@click.option("--overwrite", is_flag=True, help="Replace an existing OUT.")
@click.option("--update", is_flag=True, help="Add or replace this camera in an existing OUT (same base frame).")
@click.option("--quiet", is_flag=True, help="Print nothing but errors.")
def hand_eye(input_path, out_path, camera, base_frame, gripper_frame, board_size, method, overwrite, update, quiet):
    """Hand-eye calibration of one camera from INPUT (a pose file).

    Eye-to-hand writes T_base_camera, eye-in-hand T_gripper_camera, with the method
    and its residuals: RMS rotation and translation of each pair's loop closure, and
    the RMS reprojection of points on the board as an angle (the ranking score).
    "refined" polishes the best OpenCV answer on that reprojection.
    """
    from hrcdata.calibration.files import Calibration, CameraCalibration, read_calibration, write_calibration
    from hrcdata.calibration.handeye import solve_all_methods

    if overwrite and update:
        raise BadInputError("--overwrite and --update exclude each other: replace the file, or add a camera to it")
    if out_path.exists() and not (overwrite or update):
        raise BadInputError(f"{out_path} exists; pass --overwrite to replace it or --update to add {camera!r} to it")
    if out_path.resolve() == input_path.resolve():
        raise BadInputError(f"--out {out_path} is the input file; write the calibration elsewhere")
    data = dataclasses.replace(load_hand_eye_input(input_path), target_size_m=tuple(board_size))
    cameras = {}
    if update and out_path.exists():
        existing = read_calibration(out_path)
        if existing.base_frame != base_frame:
            raise BadInputError(f"{out_path}: its base frame is {existing.base_frame!r}, not {base_frame!r}; "
                                "pass --base-frame to match, or write another file")
        cameras = dict(existing.cameras)
    results = solve_all_methods(data)
    if not quiet:
        click.echo(f"{data.source}: {data.setup}, {len(data.pairs)} pose pairs")
        click.echo(f"  {'method':<18} {'rot rms deg':>11} {'trans rms mm':>12} {'reproj rms mrad':>15}")
        for r in results:
            s = r.residuals
            click.echo(f"  {r.method:<18} {s.rotation_rms_deg:>11.4f} {s.translation_rms_m * 1e3:>12.3f} "
                       f"{s.reprojection_rms_mrad:>15.4f}")
    chosen = results[0] if method == "best" else next((r for r in results if r.method == method), None)
    if chosen is None:
        raise BadInputError(f"{data.source}: method {method} failed on these pose pairs; use --method best")
    # Intrinsics calibrated earlier for this camera stay with it.
    known = cameras[camera].intrinsics if camera in cameras else None
    cameras[camera] = CameraCalibration(data.setup, chosen.T_camera, chosen.method, chosen.residuals.as_dict(),
                                        intrinsics=known, gripper_frame=gripper_frame if data.setup == "eye-in-hand" else None)
    write_calibration(out_path, Calibration(base_frame, cameras))
    if not quiet:
        click.echo(f"wrote {out_path}: {camera} ({chosen.method})")
