"""Batched MuJoCo simulation: worlds, domain randomisation, pushes, observation builders."""
