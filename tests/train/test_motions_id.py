"""The motions id a training run records names each library and its version."""

from __future__ import annotations

from lwbc.train.run import resolve_motions


def test_builtin_motions_id_carries_the_generator_version() -> None:
    """A teacher trained on the built-in library says which generation of it (a new generator must not pass as
    the old library)."""
    from lwbc.motion.builtin import GENERATOR_VERSION

    clips, ident = resolve_motions("builtin")
    assert ident == f"builtin@{GENERATOR_VERSION}" and len(clips) == 29
