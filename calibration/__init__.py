"""hrcdata.calibration: where the cameras are, and the calibration files.

- `charuco`: the ChArUco board, its detection and PnP; `extrinsics`: a transform tree
  over /tf_static and /tf, pose pairs from board observations; `handeye`: every OpenCV
  hand-eye method plus a reprojection refinement, chosen by a left-out pair's residual;
  `recorded`: a calibration recording (`hrcdata record calibration`) into pose pairs;
  `registration`: two depth cameras' relative pose refined by ICP (open3d); `files`: the
  calibration YAML and the hand-eye pose JSON (docs/calibration.md); `synthetic`:
  hand-eye scenes with a known answer, for tests and benchmarks.
"""
