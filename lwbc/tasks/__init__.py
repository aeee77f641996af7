"""The tracking task: the one environment that training and evaluation step.

:mod:`lwbc.tasks.tracking` (the task and its configuration), :mod:`lwbc.tasks.reference` (reference
motions), :mod:`lwbc.tasks.terms` (reward and termination terms by name, in tables; presets are
data), :mod:`lwbc.tasks.rewards` / :mod:`lwbc.tasks.tracker_rewards` (their kernels),
:mod:`lwbc.tasks.sampling` (start phases) and :mod:`lwbc.tasks.mirror` (the left/right mirror map).
"""
