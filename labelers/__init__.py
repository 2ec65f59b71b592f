"""hrcdata.labelers: each agent's state and action, frame by frame and decision by decision.

- `scene`: the scene frames a labeler reads (hands, the onions each agent's camera sees,
  the gripper), from the truth (`OraclePerception`) or `tracked_scene`: from
  perception's tracks and the recording's rig;
- `rules`: the rule-based labeler on the scene; `sanet`, `sanet_labeler`,
  `sanet_training`: the SA-Net-style network on the facing camera's frames;
- `decoding`: frame posteriors decoded into decisions under the task's grammar;
  `steps`: frame labels collapsed into one step per decision;
- `robot_senses`: the closed loop's robot seeing through its own camera.
"""
