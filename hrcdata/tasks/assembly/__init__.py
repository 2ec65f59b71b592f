"""Collaborative table assembly as an open human-robot team (thesis 7.1.1, 7.3.2; the
oDec-MDP of 7.2.1): parts, subtasks and their preconditions, each agent's local state
(TaskName, TaskStatus, Collab), the eight actions, the team id, the team and state
transitions, the reward and the scripted expert.

- `mdp`: everything above, in plain Python, with the choices the thesis leaves open
  written down against the thesis's words (its docstring);
- `spec`: the task as data (`TaskSpec`, `ASSEMBLY`), what the pipeline's stages read.

Everything in `mdp` is re-exported here: `from hrcdata.tasks import assembly as A`, then
`A.start_state`, `A.team_step`, `A.expert_actions`, `A.PARTS`, ...
"""

from hrcdata.tasks.assembly.mdp import *  # noqa: F401,F403
from hrcdata.tasks.assembly.mdp import __all__  # noqa: F401
