"""Policies: the teacher actor, the CVAE and MLP students, the checkpoint format, ONNX export.

Import the submodules directly (``lwbc.policies.checkpoint``, ``.students``, ``.teacher``,
``.export``, ``.bench``); this package imports nothing so that ``import lwbc.policies`` stays
free of torch.
"""
