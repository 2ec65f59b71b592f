"""Rigs as data (`RigSpec`): cameras, frames, hands and grippers, the workspace and
the task's parameters, from a YAML file (`load_rig`) or a recording's `hrcdata.rig`
metadata record (`rig_of_recording`); `resolve_rig` picks which one a recording is
read with. The format: docs/rig.md.
"""

from hrcdata.rigs.resolve import RigChoice, ResolvedRig, default_rig, resolve_rig, rig_of_recording  # noqa: F401
from hrcdata.rigs.spec import (  # noqa: F401
    RIG_RECORD, AgentRig, CameraRole, RigSpec, Workspace, load_rig, rig_from_dict, rig_from_json,
)
