"""PyBullet work cells with exact ground truth.

- `hrcdata.sim.sorting_cell`: the collaborative onion-sorting cell (`SortingCell`,
  `SortingCellConfig`), the recorder's source of `SimTick`s.
- `hrcdata.sim.camera`: camera models (TinyRenderer intrinsics, OpenCV poses), the
  depth-sensor degradation and the lighting schedule.
- `hrcdata.sim.agents`: the Franka Panda (IK) and the kinematic human proxy.
- `hrcdata.sim.onions`: irregular, textured onion meshes with one-sided blemishes.

Modules are imported on demand: importing `hrcdata.sim` does not start PyBullet.
"""
