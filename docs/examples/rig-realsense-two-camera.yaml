# A real sorting rig: two Intel RealSense D435 on tripods, one behind each agent,
# recorded with `ros2 launch realsense2_camera rs_launch.py camera_name:=front
# align_depth.enable:=true` (and camera_name:=back), the robot's /tf, /tf_static and
# /joint_states. Use it with `hrcdata extract BAG --rig rig.yaml` (or `perceive`).
# Every field is checked: a field the format does not know, a camera the bag lacks or a
# frame its /tf never gives is one error line naming this file and the field.
rig: lab-two-d435                # a name, kept in each dataset's provenance
task: sorting                    # a registered task (`hrcdata.tasks.TASKS`)
base_frame: base_link            # the frame tracks and datasets are in; omit for the root of /tf
world_frame: world               # the frame the task's regions are given in (belt along +x)

cameras:                         # by the names discovery gives them (`hrcdata record info BAG`)
  front:                         # behind the robot, looking across the belt at the person
    faces: human                 # the person's glove and the onions in front of them
    verdict_for: [robot]         # the robot's view of a blemish: the camera on its side
  back:                          # over the person's shoulder, looking at the robot
    faces: robot
    verdict_for: [human]

agents:
  robot:
    hand_frame: tool0            # the /tf frame of the gripper's centre (its TCP)
    gripper_joints: [finger_joint_left, finger_joint_right]   # prismatic, summed to the opening
  human:
    hand_label: glove            # found by the detector's glove class

workspace:                       # objects are only where the cell is (drops passers-by)
  frame: world                   # any frame /tf_static places
  box: [-1.2, 1.2, -0.8, 0.7, 0.4, 1.8]   # x0, x1, y0, y1, z0, z1 in metres

task_parameters:                 # the sorting task's (docs/rig.md)
  belt_speed_m_s: 0.05           # measured: the belt's speed
  reach_s: {robot: 2.1, human: 1.4}   # slowest choice-to-grasp of each agent, seconds
