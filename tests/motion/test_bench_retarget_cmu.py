"""`lwbc bench retarget` finds the CMU clips through $LWBC_CMU_DIR and says whether it used them."""

from __future__ import annotations

from pathlib import Path

import pytest

from lwbc.motion import bench


def test_cmu_folder_follows_the_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """$LWBC_CMU_DIR wins over the shared folder; a folder without manifest.json is no CMU folder."""
    monkeypatch.setenv("LWBC_CMU_DIR", str(tmp_path))
    assert bench.cmu_folder() is None
    (tmp_path / "manifest.json").write_text("[]")
    assert bench.cmu_folder() == tmp_path.resolve()


def test_summary_says_whether_cmu_clips_were_included(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Without CMU clips the summary says so (and names no folder)."""
    from lwbc.motion.builtin import builtin_motions

    monkeypatch.setenv("LWBC_CMU_DIR", str(tmp_path / "absent"))
    short = [m for m in builtin_motions() if m.name == "stand_still"]
    monkeypatch.setattr(bench, "benchmark_sources", lambda include_cmu=True: ({"builtin": short}, []))
    summary = bench.bench_retarget()
    assert summary["cmu_included"] is False and summary["cmu_dir"] is None and summary["num_clips"] == 1


def test_cmu_clips_are_included_from_the_environment(cmu_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Pointed at the CMU folder, the benchmark set holds its clips and says where they came from."""
    monkeypatch.setenv("LWBC_CMU_DIR", str(cmu_dir))
    sources, failures = bench.benchmark_sources()
    assert "cmu" in sources and len(sources["cmu"]) >= 1 and not failures
