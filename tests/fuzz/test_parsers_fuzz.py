"""Every parser answers arbitrary or mutated input with a result or one LwbcError, never another exception.

Bounded example counts keep this in the default suite (a few seconds); a failure prints the
smallest input hypothesis found.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lwbc.errors import LwbcError

# Deterministic in the default suite (the same examples every run, so CI cannot fail by chance);
# LWBC_FUZZ_EXAMPLES=N explores N fresh random examples per parser.
_EXPLORE = int(os.environ.get("LWBC_FUZZ_EXAMPLES", "0"))
FUZZ = settings(max_examples=_EXPLORE or 60, derandomize=not _EXPLORE, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])
CMU = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "cmu" / "bvh"


def _one_error_or_result(call, *args):
    try:
        return call(*args)
    except LwbcError as error:
        assert "\n" not in str(error).strip() or len(str(error)) < 2000
        return None


def _mutate(data: bytes, positions: list[int], values: list[int]) -> bytes:
    out = bytearray(data)
    for p, v in zip(positions, values):
        if out:
            out[p % len(out)] = v
    return bytes(out)


def _write(data: bytes, suffix: str) -> Path:
    handle = tempfile.NamedTemporaryFile(suffix=suffix, delete=False)
    handle.write(data)
    handle.close()
    return Path(handle.name)


@FUZZ
@given(st.text(max_size=300))
def test_plan_parser(text: str) -> None:
    from lwbc.eval.plan import parse_plan

    _one_error_or_result(parse_plan, text, "<fuzz>")


@FUZZ
@given(st.text(max_size=400))
def test_suite_parser_on_arbitrary_text(text: str) -> None:
    from lwbc.eval.suite import parse_suite

    _one_error_or_result(parse_suite, text, "<fuzz>")


@FUZZ
@given(st.lists(st.integers(0, 10_000), min_size=1, max_size=4), st.lists(st.sampled_from(
    [b"0", b"-1", b"1e9", b"\"x\"", b"[", b"]", b"=", b"\n", b"nan", b"inf", b"true"]), min_size=1, max_size=4))
def test_suite_parser_on_mutated_shipped_suites(positions, tokens) -> None:
    from lwbc.eval.suite import parse_suite, resolve_suite_path

    text = resolve_suite_path("smoke").read_bytes()
    for p, tok in zip(positions, tokens):
        p %= len(text)
        text = text[:p] + tok + text[p:]
    try:
        decoded = text.decode("utf-8")
    except UnicodeDecodeError:
        return
    _one_error_or_result(parse_suite, decoded, "<fuzz>")


@FUZZ
@given(st.binary(max_size=600))
def test_motion_library_reader_on_arbitrary_bytes(data: bytes) -> None:
    from lwbc.motion.library import load_motion_library

    path = _write(data, ".npz")
    try:
        _one_error_or_result(load_motion_library, path)
    finally:
        path.unlink()


@pytest.fixture(scope="module")
def small_library_bytes(tiny_clips) -> bytes:
    from lwbc.motion.library import MotionLibrary
    from lwbc.robot.joints import JOINT_NAMES_27, KEYPOINT_NAMES

    lib = MotionLibrary(num_dof=27, joint_names=JOINT_NAMES_27, keypoint_names=KEYPOINT_NAMES, fps=50.0,
                        clips=(tiny_clips[0],), build_config={})
    with tempfile.TemporaryDirectory() as tmp:
        return lib.save(Path(tmp) / "lib.npz").read_bytes()


@FUZZ
@given(st.lists(st.integers(0, 1 << 20), min_size=1, max_size=6), st.lists(st.integers(0, 255), min_size=1,
                                                                               max_size=6))
def test_motion_library_reader_on_mutated_libraries(small_library_bytes, positions, values) -> None:
    from lwbc.motion.library import load_motion_library

    path = _write(_mutate(small_library_bytes, positions, values), ".npz")
    try:
        _one_error_or_result(load_motion_library, path)
    finally:
        path.unlink()


@FUZZ
@given(st.binary(max_size=600))
def test_checkpoint_reader_on_arbitrary_bytes(data: bytes) -> None:
    from lwbc.policies.checkpoint import read_checkpoint

    path = _write(data, ".pt")
    try:
        _one_error_or_result(read_checkpoint, path)
    finally:
        path.unlink()


@FUZZ
@given(st.text(max_size=500))
def test_bvh_parser_on_arbitrary_text(text: str) -> None:
    from lwbc.motion.bvh import parse_bvh

    path = _write(text.encode("utf-8", "surrogatepass"), ".bvh")
    try:
        _one_error_or_result(parse_bvh, path)
    finally:
        path.unlink()


@pytest.mark.skipif(not CMU.is_dir(), reason="CMU clips not found at ../shared/data/cmu")
@FUZZ
@given(st.lists(st.integers(0, 1 << 16), min_size=1, max_size=4), st.lists(st.sampled_from(
    [b"x", b"-", b"\n", b"{", b"}", b"1e308", b"nan", b" "]), min_size=1, max_size=4))
def test_bvh_parser_on_mutated_mocap(positions, tokens) -> None:
    from lwbc.motion.bvh import parse_bvh

    text = (CMU / "141_16.bvh").read_bytes()[:20000]
    for p, tok in zip(positions, tokens):
        p %= len(text)
        text = text[:p] + tok + text[p:]
    path = _write(text, ".bvh")
    try:
        _one_error_or_result(parse_bvh, path)
    finally:
        path.unlink()


@FUZZ
@given(st.binary(max_size=600))
def test_mcap_reader_on_arbitrary_bytes(data: bytes) -> None:
    from lwbc.eval.recording import read_rollout

    path = _write(b"\x89MCAP0\r\n" + data if data[:1] == b"\x00" else data, ".mcap")
    try:
        _one_error_or_result(read_rollout, path)
    finally:
        path.unlink()
