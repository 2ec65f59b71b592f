"""The protocol both sorters follow in the cell: what an agent observes of its own
state, when it contends for the belt during an action, and who yields.

- Observed local state (`observed_state`): the onion location is where the onion in
  focus is (on the belt, or carried: in front / at home with the hand), the
  end-effector location is the hand's last named region (`regions.eef_region`), the
  prediction is the agent's current belief.
- Contention (`contends`): between actions (and while waiting in Noop) an agent
  contends for the belt as its observed state says (`mdp.contends_for_belt`); during
  an action the action says where the hand goes: a Pick until its onion is grasped
  and lifted off the belt, a PlaceOnConveyor until the release; Detect, Inspect and
  PlaceInBin never do. (The observed state alone would mislead: a hand carrying a Good
  onion to the front for inspection is observed InFront/Good, yet is not about to put
  it back.) Both agents contending is an interaction.
- Yielding (`robot_yields`): the human has priority. In an interaction the robot cuts
  its action short and decides again (the expert then waits, Noop), except mid-grasp
  at the belt (onion and gripper on the conveyor), where finishing the pick is what
  clears the shared region. An action chosen in an interaction state (by a policy
  other than the expert, which waits there) is not cut short: the policy chose to act
  in the interaction, and asking it again every tick would only restart the motion.
  The human's hand then waits above the belt until the
  robot's has left, at most HUMAN_GATE_MAX_S, so the two never reach into the belt at
  once and no state can hold the human for ever.
"""

from __future__ import annotations

from hrcdata.tasks.sorting.mdp import Action, Eef, LocalState, Onion, contends_for_belt

HUMAN_GATE_MAX_S = 5.0  # longest the human's hand waits above the belt for the robot's to leave


def observed_state(has_focus: bool, held: bool, eef: int, prediction: int) -> LocalState:
    """An agent's observed local state (interaction 0: set it from both agents)."""
    if not has_focus:
        onion = Onion.Unknown
    elif held:
        onion = {int(Eef.InFront): Onion.InFront, int(Eef.AtHome): Onion.AtHome}.get(eef, Onion.OnConveyor)
    else:
        onion = Onion.OnConveyor
    return LocalState(int(onion), eef, prediction, 0)


def contends(action: int | None, observed: LocalState, held: bool, hand_over_belt: bool) -> bool:
    """Whether the agent is headed into the belt; `action` is the one under way (None
    between actions)."""
    if action is None or action == Action.Noop:
        return contends_for_belt(observed)
    if action == Action.Pick:
        return not held or hand_over_belt
    if action == Action.PlaceOnConveyor:
        return held
    return False


def robot_yields(state: LocalState, action_under_way: int | None, decided_in_interaction: bool = False) -> bool:
    """The robot cuts its action under way short in `state` (module docstring);
    `decided_in_interaction`: that action was chosen in an interaction state."""
    mid_grasp = state.onion == Onion.OnConveyor and state.eef == Eef.OnConveyor
    return bool(state.interaction and action_under_way is not None and action_under_way != Action.Noop
                and not mid_grasp and not decided_in_interaction)
