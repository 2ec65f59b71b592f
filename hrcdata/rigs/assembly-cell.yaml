# The simulated assembly cell's rig (`hrcdata record assembly` with its defaults): what a
# recording without an hrcdata.rig record is read with for --task assembly. A recording
# of the cell carries its own. The format: docs/rig.md.
rig: assembly-cell
task: assembly
base_frame: panda_link0          # the frame datasets and part poses are in (the root of /tf)
world_frame: world
cameras:
  cam_front:    {faces: robot}   # from the human's side, over the bench at the robot
  cam_side:     {faces: human}   # from the robot's right, across the bench at the human's side
  cam_overhead: {}               # above the stock and assembly areas, 22° off vertical
agents:
  robot: {hand_frame: panda_grasptarget, gripper_joints: [panda_finger_joint1, panda_finger_joint2]}
  human: {hand_label: glove}
workspace:                       # the bench top, up to above a standing leg
  frame: world
  box: [-0.6, 0.6, -0.4, 0.4, 0.7, 1.35]
task_parameters:
  robot_step_s: 2.5              # one of the robot's decisions played (a pick, a place, a hold)
  human_step_s: 2.0              # one of the human's (a pick, a place, a screw)
  human_walk_s: 1.69             # from the waiting spot by the door to the bench, at 1 m/s
