# The simulated sorting cell's rig (`hrcdata record sorting` with its defaults): what a
# recording without an hrcdata.rig record is read with for --task sorting. A recording
# of the cell carries its own rig (another --belt-speed changes task_parameters).
# The format: docs/rig.md.
rig: sorting-cell
task: sorting
base_frame: panda_link0          # the frame datasets and tracks are in (the root of /tf)
world_frame: world               # the frame the task's regions are given in
cameras:
  cam_robot:    {faces: human, verdict_for: [robot]}   # behind the robot, looking at the human
  cam_human:    {faces: robot, verdict_for: [human]}   # over the human's shoulder, at the robot
  cam_overhead: {}                                     # straight down on the belt
agents:
  robot: {hand_frame: panda_grasptarget, gripper_joints: [panda_finger_joint1, panda_finger_joint2]}
  human: {hand_label: glove}
workspace:                       # the belt's length, beyond the bins, to above the inspection poses
  frame: world
  box: [-1.45, 1.45, -0.85, 0.65, 0.45, 1.70]
task_parameters:
  belt_speed_m_s: 0.03
  reach_s: {robot: 1.8, human: 1.56}   # from a choice to the grasp, at the slowest
