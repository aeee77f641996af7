"""``lwbc eval --help`` names every test controller a user can pass."""

from __future__ import annotations

import pytest

from lwbc.cli import main
from lwbc.eval.policies import TEST_POLICIES


def test_eval_help_lists_every_test_controller(capsys: pytest.CaptureFixture[str]) -> None:
    """A controller added to the evaluation must show up where users look for it."""
    with pytest.raises(SystemExit):
        main(["eval", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name in TEST_POLICIES:
        assert name in text, name
