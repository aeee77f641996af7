"""Suite files: shipped suites parse, and bad files fail with one message naming file, line and key."""

from pathlib import Path

import pytest

from lwbc.errors import LwbcError
from lwbc.eval.suite import SHIPPED_SUITES_DIR, load_suite, parse_suite, resolve_suite_path, shipped_suite_names

REPO_SUITES = Path(__file__).resolve().parents[2] / "suites"
GOOD = 'format_version = 1\nname = "t"\n[episodes]\nseeds = 2\n'


def test_every_shipped_suite_parses() -> None:
    """A shipped suite that does not parse would break `lwbc eval <name>` for every user."""
    assert {"tracking", "smoke"} <= set(shipped_suite_names())
    for name in shipped_suite_names():
        assert load_suite(name).name == name


def test_repo_copies_match_the_packaged_suites() -> None:
    """The user-facing suites/ folder must say exactly what the installed package runs."""
    packaged = {p.name: p.read_bytes() for p in SHIPPED_SUITES_DIR.glob("*.toml")}
    repo = {p.name: p.read_bytes() for p in REPO_SUITES.glob("*.toml")}
    assert packaged == repo


def test_name_and_path_both_resolve(tmp_path: Path) -> None:
    """A name finds the packaged file; a path is used as given."""
    assert resolve_suite_path("smoke") == SHIPPED_SUITES_DIR / "smoke.toml"
    file = tmp_path / "mine.toml"
    file.write_text(GOOD)
    assert load_suite(str(file)).episodes.seeds == 2
    with pytest.raises(LwbcError, match="shipped suites: .*smoke"):
        resolve_suite_path("no_such_suite")


def test_unknown_key_names_file_line_and_allowed_keys() -> None:
    """A typo must point at the line and list what is allowed."""
    with pytest.raises(LwbcError, match=r"x\.toml: line 4, unknown key 'seedz' in \[episodes\]; allowed keys: .*seeds"):
        parse_suite('format_version = 1\nname = "t"\n[episodes]\nseedz = 2\n', "x.toml")


def test_wrong_type_is_rejected() -> None:
    """`pushes = 1` is not a boolean: strict types catch silent misconfiguration."""
    with pytest.raises(LwbcError, match=r"\[perturbations\] pushes must be true or false"):
        parse_suite('format_version = 1\nname = "t"\n[perturbations]\npushes = 1\n', "x.toml")


def test_unknown_metric_lists_the_valid_ones() -> None:
    """Metric names are checked when the suite is read, not after an hour of simulation."""
    with pytest.raises(LwbcError, match="unknown metric 'qualty'; valid: success"):
        parse_suite('format_version = 1\nname = "t"\n[metrics]\nnames = ["qualty"]\n', "x.toml")


def test_commands_suite_rejects_reference_metrics() -> None:
    """Text-command episodes have no reference clip to score against."""
    text = ('format_version = 1\nname = "t"\n[episodes]\nsource = "commands"\nlength_s = 2.0\n'
            '[metrics]\nnames = ["motion_quality"]\n')
    with pytest.raises(LwbcError, match="need a reference clip"):
        parse_suite(text, "x.toml")


def test_invalid_toml_names_the_file() -> None:
    """A syntax error reports the file and TOML's own line/column."""
    with pytest.raises(LwbcError, match=r"x\.toml: not valid TOML .*line 1"):
        parse_suite("name = = 1", "x.toml")
