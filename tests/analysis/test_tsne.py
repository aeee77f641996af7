"""Latent structure and t-SNE: reading latents.npz, structure numbers, collection from a CVAE, errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_report import write_result

from lwbc.analysis.tsne import embed_latents, latent_structure
from lwbc.cli.tsne import run_tsne_cli
from lwbc.eval.collect import collect_latents
from lwbc.eval.latent import Latents, command_category, mirror_indices, read_latents
from lwbc.errors import LwbcError


def _clustered(spread: float) -> Latents:
    rng = np.random.default_rng(1)
    idx = np.repeat(np.arange(3), 20)
    centres = np.array([[0.0, 0.0], [4.0, 0.0], [-4.0, 0.0]])
    return Latents(centres[idx] + rng.normal(0, spread, (60, 2)), idx, np.tile(np.arange(20) * 0.1, 3),
                   ["walk", "raise the left hand", "raise the right hand"], ["walk", "raise_left", "raise_right"],
                   [-1, 2, 1])


def test_mirror_pairs_by_swapping_sides() -> None:
    """'left' and 'right' swapped finds the mirror command; symmetric commands have none."""
    assert mirror_indices(["wave the left hand", "clap", "wave the right hand"]) == [2, -1, 0]


def test_categories_by_keyword() -> None:
    """Commands fall into the paper's four categories (or 'other')."""
    got = [command_category(c) for c in ("A man walks forward", "raise your right arm", "lift the left hand",
                                         "claps twice", "sits down")]
    assert got == ["walk", "raise_right", "raise_left", "clap", "other"]


def test_silhouette_separates_clusters_from_noise() -> None:
    """Tight separated clusters score near 1; overlapping ones near 0."""
    tight, loose = latent_structure(_clustered(0.2)), latent_structure(_clustered(20.0))
    assert tight["silhouette"] > 0.8 and abs(loose["silhouette"]) < 0.2


def test_mirror_pair_distance_is_relative() -> None:
    """The left/right pair is the farthest pair: relative distance above 1."""
    pair = latent_structure(_clustered(0.2))["mirror_pairs"][0]
    assert pair["mirror"] == "raise the right hand" and pair["relative_distance"] == pytest.approx(1.5, abs=0.05)  # 8 / mean(4, 4, 8)


def test_structure_leaves_out_the_shared_standing_phase_and_mirrors_by_reflection() -> None:
    """The t-SNE page's numbers are the latent experiment's: points of the first 0.5 s (where every
    command stands the same way) do not count against the clusters, and a mirror pair placed
    symmetrically about the left/right hyperplane has mirror distance ~0 however far apart it is."""
    lat = _clustered(0.2)
    standing = lat.time_s < 0.5
    shared = Latents(np.where(standing[:, None], 0.0, lat.mu), lat.command_index, lat.time_s, lat.commands,
                     lat.categories, lat.mirror_of)
    stats = latent_structure(shared)
    assert stats["silhouette"] > 0.8  # the standing points, all at the origin, would pull it far down
    pair = stats["mirror_pairs"][0]
    assert pair["mirror_distance"] == pytest.approx(0.0, abs=0.05) and pair["relative_distance"] > 1.0


def test_embedding_is_deterministic() -> None:
    """Same latents, same seed: the same 2-D embedding."""
    mu = _clustered(0.5).mu
    np.testing.assert_array_equal(embed_latents(mu), embed_latents(mu))


def test_latents_roundtrip_and_bad_file(tmp_path) -> None:
    """Saved latents read back equal; a file missing keys names them."""
    lat = _clustered(0.2)
    back = read_latents(lat.save(tmp_path / "l.npz"))
    assert back.commands == lat.commands and back.mirror_of == [-1, 2, 1]
    np.savez(tmp_path / "bad.npz", mu=np.zeros((3, 2)))
    with pytest.raises(LwbcError, match="missing command_index"):
        read_latents(tmp_path / "bad.npz")


def test_latents_carry_a_format_version_and_other_versions_are_refused(tmp_path) -> None:
    """New files state version 1, files from before the version was written read as 1, a later version
    fails with one line."""
    path = _clustered(0.2).save(tmp_path / "l.npz")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    assert int(arrays["format_version"]) == 1
    np.savez(tmp_path / "old.npz", **{k: v for k, v in arrays.items() if k != "format_version"})
    assert read_latents(tmp_path / "old.npz").commands == _clustered(0.2).commands
    np.savez(tmp_path / "new.npz", **{**arrays, "format_version": np.array(2)})
    with pytest.raises(LwbcError, match="latents format_version 2; this lwbc reads format_version 1"):
        read_latents(tmp_path / "new.npz")


def test_tsne_from_result_folder(tmp_path, capsys) -> None:
    """lwbc tsne on a result folder reads its latents.npz and writes the PNG with structure numbers."""
    folder = write_result(tmp_path / "r")
    assert run_tsne_cli(str(folder), None, str(tmp_path / "t.png"), as_json=True) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert Path(result["out"]).stat().st_size > 1000 and result["points"] == 120 and result["silhouette"] > 0.5


def test_result_folder_without_latents(tmp_path) -> None:
    """A folder with no latents.npz says which file is missing."""
    folder = write_result(tmp_path / "r", artifacts=False)
    with pytest.raises(LwbcError, match="latents.npz"):
        run_tsne_cli(str(folder), None, str(tmp_path / "t.png"))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """A random CVAE (hashing encoder), a one-clip library and a two-command suite."""
    import torch
    from clipfactory import make_clip

    from lwbc.motion.library import MotionLibrary
    from lwbc.policies.checkpoint import make_contract, make_meta, save_checkpoint
    from lwbc.policies.students import make_student, make_student_cfg
    from lwbc.robot.joints import JOINT_NAMES_27, KEYPOINT_NAMES

    d = tmp_path_factory.mktemp("tiny")
    torch.manual_seed(0)
    module = make_student(make_student_cfg("cvae", "compact", text_dim=64))
    meta = make_meta("cvae", module.cfg.to_dict(), make_contract(), text_encoder={"id": "hashing:64", "dim": 64})
    ckpt = save_checkpoint(d / "cvae.pt", module, meta)
    lib = MotionLibrary(num_dof=27, joint_names=tuple(JOINT_NAMES_27), keypoint_names=tuple(KEYPOINT_NAMES),
                        fps=50.0, clips=(make_clip("stand_wave", "easy", 0.4, 0.5, 0.0),)).save(d / "m.npz")
    suite = d / "s.toml"
    suite.write_text('format_version = 1\nname = "s"\n[episodes]\nsource = "commands"\nlength_s = 0.2\n'
                     'commands = ["raise the left hand", "raise the right hand"]\n'
                     '[perturbations]\nrandomization = false\npushes = false\n[metrics]\nnames = ["success"]\n')
    return ckpt, lib, suite


def test_collect_latents_from_rollouts(tiny) -> None:
    """A CVAE rolled out on a commands suite gives one latent mean per control step and command."""
    ckpt, lib, suite = tiny
    lat = collect_latents(str(ckpt), str(suite), motions=str(lib))
    assert lat.mu.shape[0] == 2 * 10 and lat.categories == ["raise_left", "raise_right"] and lat.mirror_of == [1, 0]
    np.testing.assert_allclose(lat.time_s[:3], [0.0, 0.02, 0.04])
    assert not np.allclose(lat.mu[lat.command_index == 0], lat.mu[lat.command_index == 1])


def test_clip_suite_is_refused(tiny) -> None:
    """A clip-tracking suite has no commands to collect latents under."""
    ckpt, lib, _ = tiny
    with pytest.raises(LwbcError, match="source is 'commands'"):
        collect_latents(str(ckpt), "smoke", motions=str(lib))
