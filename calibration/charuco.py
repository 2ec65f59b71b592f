"""ChArUco boards: detection, board pose (T_camera_target), intrinsics, and an exact renderer.

OpenCV 4.x aruco API only (NOTES.md): `cv2.aruco.CharucoBoard(...)`,
`cv2.aruco.CharucoDetector(board).detectBoard(img)`, `board.matchImagePoints`. The
board frame is OpenCV's: origin at the board's top-left corner as printed, x along
the columns, y along the rows, z into the board.

`render_board` draws what a pinhole camera with plumb-bob distortion sees of the
board at a known pose, by casting each pixel's ray (undistorted exactly, iteratively)
onto the board plane (`CameraIntrinsics.normalised_rays`), 3x3 supersampled. It is the reference for the intrinsics and
hand-eye tests and benchmarks, so what is detected in it can be checked against a
known K, D and pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from hrcdata.errors import BadInputError
from hrcdata.geometry import CameraIntrinsics, make_transform

# A corner set this small gives PnP and calibrateCamera too little to hold on to.
MIN_CORNERS = 6
# White paper around the printed pattern in `render_board`.
PAPER_MARGIN_M = 0.01


@dataclass(frozen=True)
class CharucoTarget:
    """A printed ChArUco board: squares, their size and the marker dictionary."""

    squares_x: int = 7
    squares_y: int = 5
    square_m: float = 0.03
    marker_m: float = 0.022
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self):
        if self.squares_x < 3 or self.squares_y < 3:
            raise ValueError(f"a ChArUco board needs at least 3x3 squares, got {self.squares_x}x{self.squares_y}")
        if not 0 < self.marker_m < self.square_m:
            raise ValueError(f"need 0 < marker_m < square_m, got {self.marker_m} and {self.square_m}")
        if not hasattr(cv2.aruco, self.dictionary):
            raise ValueError(f"unknown aruco dictionary {self.dictionary!r}")

    @property
    def size_m(self) -> tuple[float, float]:
        return self.squares_x * self.square_m, self.squares_y * self.square_m

    def board(self) -> "cv2.aruco.CharucoBoard":
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_m, self.marker_m, dictionary)

    def corner_points(self) -> np.ndarray:
        """[N, 3] inner chessboard corners in the board frame (index = ChArUco id)."""
        return np.asarray(self.board().getChessboardCorners(), dtype=np.float64).reshape(-1, 3)


@dataclass(frozen=True)
class BoardDetection:
    """ChArUco corners found in one image: ids, pixel positions [N, 2], board points [N, 3]."""

    ids: np.ndarray
    image_points: np.ndarray
    object_points: np.ndarray


@dataclass(frozen=True)
class BoardPose:
    """The board's pose in the camera and how well it reprojects."""

    T_camera_target: np.ndarray
    reprojection_rms_px: float
    n_corners: int


class BoardDetector:
    """Finds a board's ChArUco corners in RGB or grey uint8 images."""

    def __init__(self, target: CharucoTarget):
        self.target = target
        self._board = target.board()
        self._detector = cv2.aruco.CharucoDetector(self._board)

    def detect(self, image: np.ndarray) -> BoardDetection | None:
        """The corners seen, or None when fewer than MIN_CORNERS are."""
        grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        corners, ids, _, _ = self._detector.detectBoard(grey)
        if ids is None or len(ids) < MIN_CORNERS:
            return None
        object_points, image_points = self._board.matchImagePoints(corners, ids)
        return BoardDetection(ids.ravel().astype(int), image_points.reshape(-1, 2).astype(np.float64),
                              object_points.reshape(-1, 3).astype(np.float64))


def estimate_board_pose(points: BoardDetection, intrinsics: CameraIntrinsics) -> BoardPose | None:
    """T_camera_target from detected corners (iterative PnP on the distorted pixels), or
    None when PnP fails or the board would lie behind the camera."""
    if len(points.ids) < MIN_CORNERS:
        return None
    K, D = intrinsics.K, np.asarray(intrinsics.distortion, float)
    ok, rvec, tvec = cv2.solvePnP(points.object_points, points.image_points, K, D, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok or tvec[2, 0] <= 0:
        return None
    projected, _ = cv2.projectPoints(points.object_points, rvec, tvec, K, D)
    rms = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - points.image_points) ** 2, axis=1))))
    return BoardPose(make_transform(cv2.Rodrigues(rvec)[0], tvec.ravel()), rms, len(points.ids))


def project_corners(target: CharucoTarget, intrinsics: CameraIntrinsics, T_camera_target: np.ndarray,
                    corner_noise_px: float = 0.0, rng: np.random.Generator | None = None) -> BoardDetection | None:
    """The corners a perfect detector would report (plus Gaussian pixel noise): those in
    front of the camera and inside the image. None when fewer than MIN_CORNERS are."""
    pts = target.corner_points()
    R, t = T_camera_target[:3, :3], T_camera_target[:3, 3]
    in_front = (pts @ R.T + t)[:, 2] > 0
    uv, _ = cv2.projectPoints(pts, cv2.Rodrigues(R)[0], t, intrinsics.K, np.asarray(intrinsics.distortion, float))
    uv = uv.reshape(-1, 2)
    if corner_noise_px > 0:
        uv = uv + (rng or np.random.default_rng()).normal(scale=corner_noise_px, size=uv.shape)
    inside = in_front & (uv[:, 0] >= 0) & (uv[:, 0] <= intrinsics.width - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= intrinsics.height - 1)
    if inside.sum() < MIN_CORNERS:
        return None
    ids = np.flatnonzero(inside)
    return BoardDetection(ids, uv[inside], pts[inside])


# ----------------------------------------------------------------------------- intrinsics
@dataclass(frozen=True)
class IntrinsicsCalibration:
    """cv2.calibrateCamera's answer on ChArUco views."""

    intrinsics: CameraIntrinsics
    reprojection_rms_px: float
    views_used: int
    views_total: int
    per_view_rms_px: tuple[float, ...] = field(default=())


def calibrate_intrinsics(images, target: CharucoTarget, where: str = "images", fix_k3: bool = True) -> IntrinsicsCalibration:
    """K and plumb-bob D (k1, k2, p1, p2, k3) from ChArUco views of one camera.

    k3 stays 0 unless fix_k3 is False: with a board that seldom reaches the image
    corners it trades off against k2 and overfits (the usual advice for lenses that
    are not fisheye).

    Views with fewer than MIN_CORNERS corners are skipped; fewer than 3 usable views
    (or images of different sizes) raise BadInputError."""
    detector = BoardDetector(target)
    detections, size = [], None
    images = list(images)
    for k, image in enumerate(images):
        shape = image.shape[:2]
        if size is not None and shape != size:
            raise BadInputError(f"{where}: image {k} is {shape[1]}x{shape[0]}, the first was {size[1]}x{size[0]}; "
                                "calibrate one camera at one resolution")
        size = shape
        found = detector.detect(image)
        if found is not None:
            detections.append(found)
    if len(detections) < 3:
        raise BadInputError(f"{where}: the board ({target.squares_x}x{target.squares_y} squares, {target.dictionary}) was "
                            f"found in {len(detections)} of {len(images)} images; intrinsics need at least 3 views of it")
    h, w = size
    obj = [d.object_points.astype(np.float32) for d in detections]
    img = [d.image_points.astype(np.float32) for d in detections]
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    rms, K, D, rvecs, tvecs = cv2.calibrateCamera(obj, img, (w, h), None, None, flags=flags)
    per_view = []
    for o, i, r, t in zip(obj, img, rvecs, tvecs):
        p, _ = cv2.projectPoints(o, r, t, K, D)
        per_view.append(float(np.sqrt(np.mean(np.sum((p.reshape(-1, 2) - i) ** 2, axis=1)))))
    return IntrinsicsCalibration(CameraIntrinsics.from_K(K, w, h, D.ravel()[:5]), float(rms), len(detections),
                                 len(images), tuple(per_view))


# ----------------------------------------------------------------------------- rendering
def board_texture(target: CharucoTarget, pixels_per_m: float) -> tuple[np.ndarray, float]:
    """The printed board as a grey uint8 image (no margin) and its exact pixels per
    metre (at least the one asked, rounded so a square is a whole number of pixels,
    which generateImage needs): pixel (col, row) covers [col, col + 1) / ppm."""
    square_px = int(np.ceil(target.square_m * pixels_per_m))
    size = (target.squares_x * square_px, target.squares_y * square_px)
    return target.board().generateImage(size, marginSize=0, borderBits=1), square_px / target.square_m


def render_board(target: CharucoTarget, intrinsics: CameraIntrinsics, T_camera_target: np.ndarray,
                 background: np.ndarray | int = 150, supersample: int = 3, noise_std: float = 0.0,
                 blur_sigma_px: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
    """Grey uint8 [H, W] image of the board at T_camera_target (see module docstring).

    background: a grey level or a [H, W] uint8 image behind the board. noise_std:
    Gaussian sensor noise in grey levels; blur_sigma_px: optical blur."""
    h, w, s = intrinsics.height, intrinsics.width, int(supersample)
    # Sample j of the fine grid sits at (j + 0.5) / s - 0.5 in OpenCV pixel coordinates
    # (pixel i spans [i - 0.5, i + 0.5]), so INTER_AREA averages s x s samples per pixel.
    uu, vv = np.meshgrid((np.arange(w * s) + 0.5) / s - 0.5, (np.arange(h * s) + 0.5) / s - 0.5)
    xy = intrinsics.normalised_rays(uu.ravel(), vv.ravel())
    rays = np.column_stack([xy, np.ones(len(xy))])
    R, t = T_camera_target[:3, :3], T_camera_target[:3, 3]
    normal = R[:, 2]
    denom = rays @ normal
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (normal @ t) / denom
    board_xy = ((rays * depth[:, None]) - t) @ R  # board-frame coordinates of each hit
    # Texture finer than the samples where the board is nearest.
    w_m, h_m = target.size_m
    corners = np.array([[0, 0, 0], [w_m, 0, 0], [0, h_m, 0], [w_m, h_m, 0]]) @ R.T + t
    texture, ppm = board_texture(target, 3.0 * s * max(intrinsics.fx, intrinsics.fy) / max(corners[:, 2].min(), 0.05))
    # The print has a white paper margin around the pattern, as real boards do.
    pad = int(round(PAPER_MARGIN_M * ppm))
    texture = cv2.copyMakeBorder(texture, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    texture = texture.astype(np.float32)
    map_x = (board_xy[:, 0] * ppm + pad - 0.5).astype(np.float32).reshape(h * s, w * s)
    map_y = (board_xy[:, 1] * ppm + pad - 0.5).astype(np.float32).reshape(h * s, w * s)
    inside = (depth > 0).reshape(h * s, w * s) & (map_x >= -0.5) & (map_y >= -0.5) \
        & (map_x <= texture.shape[1] - 0.5) & (map_y <= texture.shape[0] - 0.5)
    board = cv2.remap(texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    back = np.broadcast_to(np.asarray(background, np.float32), (h, w))
    back = cv2.resize(np.ascontiguousarray(back), (w * s, h * s), interpolation=cv2.INTER_NEAREST)
    image = cv2.resize(np.where(inside, board, back), (w, h), interpolation=cv2.INTER_AREA)
    if blur_sigma_px > 0:
        image = cv2.GaussianBlur(image, (0, 0), blur_sigma_px)
    if noise_std > 0:
        image = image + (rng or np.random.default_rng()).normal(scale=noise_std, size=image.shape)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)
