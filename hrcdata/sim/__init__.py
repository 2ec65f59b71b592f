"""PyBullet work cells with exact ground truth.

Shared by every cell:
- `scene`: a PyBullet DIRECT client with a scratch folder, simple bodies;
- `camera`: camera models (TinyRenderer intrinsics, OpenCV poses), the depth-sensor
  degradation and the lighting schedule;
- `rig`: cameras placed in a scene, rendered with degraded depth and occlusion truth;
- `occluders`: a person walking across camera views;
- `primitives`: abstract actions as timed hand segments;
- `agents`: the Franka Panda (IK) and the kinematic human proxy;
- `onions`: irregular, textured onion meshes with one-sided blemishes.

Cells (`cells`, a registry): `cells.sorting` (`SortingCell`, `SortingCellConfig`).

Modules are imported on demand: importing `hrcdata.sim` does not start PyBullet.
"""
