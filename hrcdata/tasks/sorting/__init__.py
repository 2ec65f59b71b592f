"""Human-robot onion sorting (thesis, chapter 6.2.2): the team Dec-MDP and its rules.

- `mdp`: each agent's 96 local states (onion, eef, prediction, interaction), the six
  actions, validity, dynamics, the interaction rule and the scripted expert.

Everything in `mdp` is re-exported here: `from hrcdata.tasks import sorting as S`,
then `S.LocalState`, `S.expert_policy`, `S.transition`, ...
"""

from hrcdata.tasks.sorting.mdp import *  # noqa: F401,F403
from hrcdata.tasks.sorting.mdp import __all__  # noqa: F401
