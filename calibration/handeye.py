"""Hand-eye calibration of a camera against a robot, both set-ups, from pose pairs.

Both set-ups reduce to one equation per pose pair i, with two unknown constant
transforms X (the camera's extrinsic) and Y (where the target sits):

    eye-in-hand (camera on the wrist, board fixed):  T_base_gripper_i · X · T_camera_target_i = Y
        X = T_gripper_camera, Y = T_base_target
    eye-to-hand (camera fixed, board on the gripper): T_gripper_base_i · X · T_camera_target_i = Y
        X = T_base_camera,    Y = T_gripper_target

so A_i · X · B_i = Y with A_i = T_base_gripper_i (eye-in-hand) or its inverse
(eye-to-hand) and B_i = T_camera_target_i. Every OpenCV solver is run on the same
A_i, B_i: `cv2.calibrateHandEye` (Tsai, Park, Horaud, Andreff, Daniilidis; it gives X,
and Y is averaged from the pairs) and `cv2.calibrateRobotWorldHandEye` (Shah, Li; both
X and Y). "refined" then polishes the best closed-form answer by Levenberg-Marquardt
on the reprojection of points spread over the board: where each pair's loop
T_camera_target = X⁻¹·A_i⁻¹·Y puts them in the image, against where the measured
T_camera_target_i does. That is (to first order) the maximum-likelihood fit under
pixel noise on the corners: it weighs the depth of a far board (which PnP gets
wrong most) as little as the pixels say, which the closed-form solvers cannot; it
cut the eye-to-hand rotation error 20-40x in tools/bench_handeye.py. Each result is
scored by that reprojection RMS, as an angle (`HandEyeResiduals.reprojection_rms_mrad`;
a pose file has no focal length), with the loop's rotation and translation RMS
(E_i = Y⁻¹·A_i·X·B_i, the identity when exact) reported beside it; methods are ranked
by the same reprojection RMS of each pair left out, the method solved on the others
(`loo_reprojection_rms_mrad`): a method that fits its own pairs best (the refinement
always does, by construction) is not thereby the one that predicts a new pose best.

A method is skipped, with a note in `HandEyeSolution.skipped`, where its solver raises
(`cv2.error`, `np.linalg.LinAlgError`, or a ValueError from a degenerate input) or
returns something unusable: non-finite entries, a rotation that is not one, or a
translation beyond PLAUSIBLE_TRANSLATION_M (no camera is 10 m from its robot).

OpenCV's names `R_a2b` are the rotation of T_b_a (a-frame points into frame b), so
`R_gripper2base` is T_base_gripper; `method=` is always passed by keyword (passed
positionally it lands in an output slot, see NOTES).
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares

from hrcdata.errors import BadInputError
from hrcdata.geometry import invert_transform, make_transform

SETUPS = ("eye-in-hand", "eye-to-hand")

HAND_EYE_METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
ROBOT_WORLD_METHODS = {
    "robot_world_shah": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH,
    "robot_world_li": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI,
}
REFINED = "refined"
METHODS = (*HAND_EYE_METHODS, *ROBOT_WORLD_METHODS, REFINED)

MIN_PAIRS = 3
# Relative gripper motions turning less than this carry no usable rotation axis.
MIN_MOTION_ANGLE_DEG = 2.0
# Two motion axes closer than this are taken as one (the problem stays degenerate).
MIN_AXIS_SEPARATION_DEG = 5.0
# Tolerance on R·Rᵀ = I and det R = 1 for transforms read from files (JSON rounding).
RIGID_TOLERANCE = 1e-4
# The board the residual points are spread over when the data do not say (the
# default CharucoTarget: 7x5 squares of 3 cm), origin at a corner, in its plane.
DEFAULT_TARGET_SIZE_M = (0.21, 0.15)
# A solver answer placing the camera or the target further than this is no answer.
PLAUSIBLE_TRANSLATION_M = 10.0


def target_grid(size_m=DEFAULT_TARGET_SIZE_M) -> np.ndarray:
    """[12, 3] points on a 4x3 grid over a board of that size (target frame, z = 0)."""
    gx, gy = np.meshgrid(np.linspace(0.0, size_m[0], 4), np.linspace(0.0, size_m[1], 3))
    return np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])


def setup_unknowns(setup: str) -> tuple[str, str]:
    """Names of X and Y for a set-up: ("T_gripper_camera", "T_base_target") or
    ("T_base_camera", "T_gripper_target")."""
    check_setup(setup)
    return ("T_gripper_camera", "T_base_target") if setup == "eye-in-hand" else ("T_base_camera", "T_gripper_target")


def check_setup(setup: str, where: str = "hand-eye") -> str:
    if setup not in SETUPS:
        raise BadInputError(f"{where}: setup must be 'eye-in-hand' or 'eye-to-hand', got {setup!r}")
    return setup


def check_rigid_transform(value, where: str) -> np.ndarray:
    """A 4x4 float array that is a rigid transform, or one BadInputError line."""
    try:
        T = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise BadInputError(f"{where}: not a 4x4 matrix of numbers") from None
    if T.shape != (4, 4):
        raise BadInputError(f"{where}: must be a 4x4 nested list, got shape {T.shape}")
    if not np.isfinite(T).all():
        raise BadInputError(f"{where}: has NaN or infinite entries")
    if not np.allclose(T[3], [0, 0, 0, 1], atol=RIGID_TOLERANCE):
        raise BadInputError(f"{where}: last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=RIGID_TOLERANCE) or abs(np.linalg.det(R) - 1.0) > RIGID_TOLERANCE:
        raise BadInputError(f"{where}: rotation part is not a proper rotation (orthonormal, det +1)")
    if np.abs(T[:3, 3]).max() > 100.0:
        raise BadInputError(f"{where}: translation beyond 100 m; poses must be in metres")
    return T


@dataclass(frozen=True)
class PosePair:
    """One robot pose and what the camera saw of the target there."""

    T_base_gripper: np.ndarray
    T_camera_target: np.ndarray


@dataclass(frozen=True)
class HandEyeData:
    """Pose pairs of one camera in one set-up, checked on construction.

    Fewer than three pairs, or gripper rotations about a single axis (the translation
    along that axis is then unobservable), raise BadInputError naming `source`.
    """

    setup: str
    pairs: tuple[PosePair, ...]
    source: str = "pose pairs"
    target_size_m: tuple[float, float] = DEFAULT_TARGET_SIZE_M

    def __post_init__(self):
        check_setup(self.setup, self.source)
        if not (len(self.target_size_m) == 2 and all(0 < v < 10 for v in self.target_size_m)):
            raise BadInputError(f"{self.source}: target size must be two lengths in metres, got {self.target_size_m}")
        object.__setattr__(self, "pairs", tuple(self.pairs))
        if len(self.pairs) < MIN_PAIRS:
            raise BadInputError(f"{self.source}: {len(self.pairs)} pose pair(s); hand-eye calibration needs at least "
                                f"{MIN_PAIRS} (15 or more, spread in rotation, for an accurate result)")
        for k, pair in enumerate(self.pairs):
            check_rigid_transform(pair.T_base_gripper, f"{self.source}: pair {k} T_base_gripper")
            check_rigid_transform(pair.T_camera_target, f"{self.source}: pair {k} T_camera_target")
        check_rotation_diversity([p.T_base_gripper for p in self.pairs], self.source)

    def A(self) -> list[np.ndarray]:
        """A_i of A_i·X·B_i = Y (module docstring)."""
        if self.setup == "eye-in-hand":
            return [np.asarray(p.T_base_gripper, float) for p in self.pairs]
        return [invert_transform(p.T_base_gripper) for p in self.pairs]

    def B(self) -> list[np.ndarray]:
        return [np.asarray(p.T_camera_target, float) for p in self.pairs]


def _rotation_vector(R: np.ndarray) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(R, float))[0].ravel()


def rotation_angle_deg(R: np.ndarray) -> float:
    """Angle of a rotation matrix in degrees (robust near 0 and 180)."""
    cos = np.clip((np.trace(np.asarray(R)[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.degrees(np.arccos(cos)))


def check_rotation_diversity(T_base_grippers, where: str) -> None:
    """Refuse gripper poses whose relative rotations share one axis (or do not rotate).

    AX = XB fixes X's rotation only from two or more non-parallel motion axes; with
    one axis the solvers return an arbitrary answer with small residuals."""
    axes = []
    for Ti, Tj in itertools.combinations(T_base_grippers, 2):
        r = _rotation_vector(Ti[:3, :3].T @ Tj[:3, :3])
        if np.degrees(np.linalg.norm(r)) >= MIN_MOTION_ANGLE_DEG:
            axes.append(r / np.linalg.norm(r))
    if not axes:
        raise BadInputError(f"{where}: the gripper barely rotates between poses (all relative rotations under "
                            f"{MIN_MOTION_ANGLE_DEG} deg); move it through rotations about at least two axes")
    axes = np.array(axes)
    sin_separation = np.linalg.norm(np.cross(axes[0], axes), axis=1)
    if sin_separation.max() < np.sin(np.radians(MIN_AXIS_SEPARATION_DEG)):
        raise BadInputError(f"{where}: degenerate poses: every gripper rotation is about one axis "
                            f"({np.round(axes[0], 3).tolist()} in the gripper frame); add poses tilted about another axis")


# ----------------------------------------------------------------------------- residuals
@dataclass(frozen=True)
class HandEyeResiduals:
    """How well X and Y explain the pairs (RMS over pairs): the loop Y⁻¹·A_i·X·B_i's
    rotation and translation, and the reprojection of the target's points as an angle
    seen from the camera (1 mrad is 0.6 px at fx = 600), the ranking score."""

    rotation_rms_deg: float
    translation_rms_m: float
    reprojection_rms_mrad: float
    n_pairs: int
    loo_reprojection_rms_mrad: float = float("nan")  # each pair left out (module docstring); NaN: not computed

    @property
    def ranking_score(self) -> float:
        """The leave-one-out reprojection RMS where there is one, else the fit's own."""
        loo = self.loo_reprojection_rms_mrad
        return loo if np.isfinite(loo) else self.reprojection_rms_mrad

    def as_dict(self) -> dict[str, float]:
        out = {"rotation_rms_deg": self.rotation_rms_deg, "translation_rms_m": self.translation_rms_m,
               "reprojection_rms_mrad": self.reprojection_rms_mrad, "n_pairs": self.n_pairs}
        if np.isfinite(self.loo_reprojection_rms_mrad):
            out["loo_reprojection_rms_mrad"] = self.loo_reprojection_rms_mrad
        return out


def _normalised_projection(T_camera_target: np.ndarray, points: np.ndarray) -> np.ndarray:
    q = points @ T_camera_target[:3, :3].T + T_camera_target[:3, 3]
    return q[:, :2] / q[:, 2:3]


def _reprojection_offsets(A, B, X: np.ndarray, Y: np.ndarray, points: np.ndarray) -> np.ndarray:
    """[pairs, points, 2] normalised-image offsets between the loop's and the measured board."""
    X_inv = invert_transform(X)
    return np.stack([_normalised_projection(X_inv @ invert_transform(Ai) @ Y, points)
                     - _normalised_projection(Bi, points) for Ai, Bi in zip(A, B)])


def loop_residuals(A, B, X: np.ndarray, Y: np.ndarray, points: np.ndarray | None = None) -> HandEyeResiduals:
    points = target_grid() if points is None else points
    Y_inv = invert_transform(Y)
    loops = [Y_inv @ Ai @ X @ Bi for Ai, Bi in zip(A, B)]
    angles = [rotation_angle_deg(E[:3, :3]) for E in loops]
    offsets = [np.linalg.norm(E[:3, 3]) for E in loops]
    with np.errstate(all="ignore"):
        reprojection = _reprojection_offsets(A, B, X, Y, points)
    rms = lambda v: float(np.sqrt(np.mean(np.square(v))))  # noqa: E731
    return HandEyeResiduals(rms(angles), rms(offsets), 1e3 * float(np.sqrt(np.mean(np.sum(reprojection ** 2, axis=-1)))),
                            len(A))


def average_transform(transforms) -> np.ndarray:
    """Chordal mean: the rotation nearest the mean rotation matrix, the mean translation."""
    Ts = np.asarray(list(transforms), float)
    U, _, Vt = np.linalg.svd(Ts[:, :3, :3].mean(axis=0))
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return make_transform(R, Ts[:, :3, 3].mean(axis=0))


# ----------------------------------------------------------------------------- solvers
@dataclass(frozen=True)
class HandEyeResult:
    """One method's answer: X (`T_camera`, the camera's extrinsic), Y (`T_target`) and
    the loop residuals. Which frames X and Y relate is given by `setup_unknowns`."""

    method: str
    setup: str
    T_camera: np.ndarray
    T_target: np.ndarray
    residuals: HandEyeResiduals


def _split(Ts):
    return [T[:3, :3].copy() for T in Ts], [T[:3, 3].reshape(3, 1).copy() for T in Ts]


def solve_method(data: HandEyeData, method: str) -> HandEyeResult:
    """Run one solver on the pairs ("refined" starts from the best OpenCV one); raises
    ValueError for an unknown method."""
    A, B = data.A(), data.B()
    if method == REFINED:
        return next(r for r in solve_all_methods(data) if r.method == REFINED)
    return _solve_closed_form(data, method, A, B)


def _solve_closed_form(data: HandEyeData, method: str, A, B) -> HandEyeResult:
    if method in HAND_EYE_METHODS:
        R_a, t_a = _split(A)
        R_b, t_b = _split(B)
        R_x, t_x = cv2.calibrateHandEye(R_a, t_a, R_b, t_b, method=HAND_EYE_METHODS[method])
        X = make_transform(R_x, t_x.ravel())
        if not np.isfinite(X).all():  # before averaging Y over it (an SVD of NaN raises its own error)
            raise ValueError("non-finite camera pose")
        Y = average_transform(Ai @ X @ Bi for Ai, Bi in zip(A, B))
    elif method in ROBOT_WORLD_METHODS:
        # T_cam_world·T_world_base = T_cam_gripper·T_gripper_base (OpenCV's names) is
        # B_i·Y⁻¹ = X⁻¹·A_i⁻¹ with world := target, OpenCV's "gripper" := the frame X
        # hangs from and its "base" := the frame Y is constant in.
        R_b, t_b = _split(B)
        R_ai, t_ai = _split([invert_transform(Ai) for Ai in A])
        R_yi, t_yi, R_xi, t_xi = cv2.calibrateRobotWorldHandEye(R_b, t_b, R_ai, t_ai, method=ROBOT_WORLD_METHODS[method])
        Y = invert_transform(make_transform(R_yi, t_yi.ravel()))
        X = invert_transform(make_transform(R_xi, t_xi.ravel()))
    else:
        raise ValueError(f"unknown hand-eye method {method!r}; known: {', '.join(METHODS)}")
    return HandEyeResult(method, data.setup, X, Y, loop_residuals(A, B, X, Y, target_grid(data.target_size_m)))


def _transform_of(params: np.ndarray) -> np.ndarray:
    return make_transform(cv2.Rodrigues(params[:3])[0], params[3:6])


def _params_of(T: np.ndarray) -> np.ndarray:
    return np.concatenate([cv2.Rodrigues(np.asarray(T[:3, :3], float))[0].ravel(), T[:3, 3]])


def refine(data: HandEyeData, start: HandEyeResult) -> HandEyeResult:
    """Levenberg-Marquardt on the board points' reprojection (module docstring), from
    `start`; X and Y as rotation vector + translation (12 parameters, 24+ residuals
    per pair)."""
    A, B = data.A(), data.B()
    points = target_grid(data.target_size_m)
    measured = np.stack([_normalised_projection(Bi, points) for Bi in B])
    A_inv = [invert_transform(Ai) for Ai in A]

    def offsets(params):
        X_inv, Y = invert_transform(_transform_of(params[:6])), _transform_of(params[6:])
        return (np.stack([_normalised_projection(X_inv @ Ai_inv @ Y, points) for Ai_inv in A_inv]) - measured).ravel()

    fit = least_squares(offsets, np.concatenate([_params_of(start.T_camera), _params_of(start.T_target)]), method="lm",
                        x_scale="jac")
    X, Y = _transform_of(fit.x[:6]), _transform_of(fit.x[6:])
    return HandEyeResult(REFINED, data.setup, X, Y, loop_residuals(A, B, X, Y, points))


def unusable_reason(result: HandEyeResult) -> str | None:
    """Why a solver's answer is no answer (module docstring), or None."""
    for name, T in (("camera", result.T_camera), ("target", result.T_target)):
        T = np.asarray(T, float)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            return f"non-finite {name} pose"
        R = T[:3, :3]
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            return f"the {name} rotation is not a rotation"
        if np.linalg.norm(T[:3, 3]) > PLAUSIBLE_TRANSLATION_M:
            return f"implausible {name} translation ({np.linalg.norm(T[:3, 3]):.3g} m)"
    r = result.residuals
    if not np.isfinite([r.reprojection_rms_mrad, r.rotation_rms_deg, r.translation_rms_m]).all():
        return "non-finite residuals (the board would lie behind the camera)"
    return None


# What a solver may raise on data it cannot handle (OpenCV's own errors, a singular
# system in its linear algebra, a degenerate rotation in Rodrigues or scipy).
SOLVER_ERRORS = (cv2.error, np.linalg.LinAlgError, ValueError)


def _try(solve, method: str, skipped: dict[str, str]) -> HandEyeResult | None:
    # OpenCV logs its own complaints (e.g. Tsai's "not enough informative motions") to
    # stderr; they are reported here, as a skipped method or in its residuals.
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        with np.errstate(all="ignore"):
            result = solve()
    except SOLVER_ERRORS as err:
        skipped[method] = f"{type(err).__name__}: {' '.join(str(err).split())[:160]}"
        return None
    finally:
        cv2.utils.logging.setLogLevel(level)
    reason = unusable_reason(result)
    if reason is not None:
        skipped[method] = reason
        return None
    return result


@dataclass(frozen=True)
class HandEyeSolution:
    """Every usable method's result, best first (lowest `ranking_score`), and the
    methods skipped with why."""

    results: tuple[HandEyeResult, ...]
    skipped: dict[str, str]

    @property
    def best(self) -> HandEyeResult:
        return self.results[0]


def _fit_all(data: HandEyeData, methods, skipped: dict[str, str]) -> list[HandEyeResult]:
    """The closed-form methods' results, and "refined" from the best of them (by fit)."""
    A, B = data.A(), data.B()
    results = []
    for method in methods:
        if method == REFINED:
            continue
        result = _try(lambda: _solve_closed_form(data, method, A, B), method, skipped)
        if result is not None:
            results.append(result)
    if results and REFINED in methods:
        start = min(results, key=lambda r: r.residuals.reprojection_rms_mrad)
        refined = _try(lambda: refine(data, start), REFINED, skipped)
        if refined is not None:
            results.append(refined)
    return results


def leave_one_out_rms_mrad(data: HandEyeData, method: str) -> float:
    """RMS over pairs of the reprojection of pair i (mrad) by the method solved on the
    other pairs; NaN when fewer than MIN_PAIRS + 1 pairs, or when no fold is usable."""
    points = target_grid(data.target_size_m)
    A, B = data.A(), data.B()
    errors = []
    if len(data.pairs) <= MIN_PAIRS:
        return float("nan")
    for i in range(len(data.pairs)):
        rest = data.pairs[:i] + data.pairs[i + 1:]
        try:
            fold = HandEyeData(data.setup, rest, source=data.source, target_size_m=data.target_size_m)
        except BadInputError:  # without pair i the poses are degenerate: it cannot be left out
            continue
        found = _fit_all(fold, (method,) if method != REFINED else METHODS, {})
        result = next((r for r in found if r.method == method), None)
        if result is None:
            continue
        with np.errstate(all="ignore"):
            offsets = _reprojection_offsets(A[i:i + 1], B[i:i + 1], result.T_camera, result.T_target, points)
        errors.append(np.mean(np.sum(offsets ** 2, axis=-1)))
    if not errors or not np.isfinite(errors).all():
        return float("nan")
    return 1e3 * float(np.sqrt(np.mean(errors)))


def calibrate_hand_eye(data: HandEyeData, leave_one_out: bool = True) -> HandEyeSolution:
    """Every method on the pairs, ranked (module docstring); methods that fail or give
    no usable answer are skipped with a note. No usable method at all: BadInputError."""
    skipped: dict[str, str] = {}
    results = _fit_all(data, METHODS, skipped)
    if not results:
        notes = "; ".join(f"{m}: {why}" for m, why in skipped.items())
        raise BadInputError(f"{data.source}: no hand-eye method gave a usable answer ({notes}); check that "
                            "T_camera_target is the target's pose in the camera frame (not its inverse)")
    if leave_one_out:
        results = [dataclasses.replace(r, residuals=dataclasses.replace(
            r.residuals, loo_reprojection_rms_mrad=leave_one_out_rms_mrad(data, r.method))) for r in results]
    return HandEyeSolution(tuple(sorted(results, key=lambda r: r.residuals.ranking_score)), skipped)


def solve_all_methods(data: HandEyeData, leave_one_out: bool = True) -> list[HandEyeResult]:
    """Every usable method's result, best first (see `calibrate_hand_eye`)."""
    return list(calibrate_hand_eye(data, leave_one_out).results)


def best_result(data: HandEyeData) -> HandEyeResult:
    return calibrate_hand_eye(data).best
