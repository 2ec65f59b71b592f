"""The collaborative tasks' rules, one home each, in pure Python.

A task package holds what the simulator's scripted agents, the labelers and the
learners must agree on: the team Dec-MDP (local states, actions, dynamics, the
expert), the named regions of the work cell and the protocol both agents follow.

- `hrcdata.tasks.sorting`: human-robot onion sorting on a conveyor (thesis 6.2.2).
"""
