"""PyBullet work cells with exact ground truth.

Shared by every cell:
- `scene`: a PyBullet DIRECT client with a scratch folder, simple bodies;
- `camera`: camera models (TinyRenderer intrinsics, OpenCV poses, a wider pinhole
  render for a camera with lens distortion);
- `lens`: plumb-bob lens distortion applied to the pinhole render (camera_info's D);
- `color`, `depth`: the colour sensor (noise, exposure, blur, motion blur, vignetting)
  and the D435-like depth sensor (disparity noise, occlusion shadows, flying pixels,
  range fall-off, surface dropouts);
- `lighting`: TinyRenderer's light and its schedule (drift, a lamp switched);
- `rig_config`: a rig's knobs (image size and rate, sensor models, lenses, mount
  errors), the base of every cell's config;
- `rig`: cameras placed in a scene with their sensors and mount errors, rendered,
  with per-camera truth of what each sees (`visibility`: segmentation labels, boxes);
- `occluders`: a person walking across camera views;
- `placement`: collision-free placement of kinematic objects;
- `primitives`: abstract actions as timed hand segments;
- `agents`: the Franka Panda (IK within its joint velocity limits, fingers closing on
  an object) and the kinematic human proxy with a gloved hand (`hand`);
- `onions`: irregular, textured onion meshes with one-sided blemishes.

Cells (`cells`, a registry): `cells.sorting` (`SortingCell`, `SortingCellConfig`),
`cells.calibration`, `cells.assembly` (`AssemblyCell`, `AssemblyCellConfig`).

Modules are imported on demand: importing `hrcdata.sim` does not start PyBullet.
"""
