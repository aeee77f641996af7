"""Policies: the observation/action contract, the checkpoint format, the teacher actor, the CVAE and MLP
students, opening a policy file, ONNX export.

Import the submodules directly (``lwbc.policies.contract``, ``.checkpoint``, ``.loading``, ``.students``,
``.teacher``, ``.export``, ``.onnx_runtime``, ``.bench``); this package imports nothing so that
``import lwbc.policies`` stays free of torch.
"""
