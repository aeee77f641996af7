"""CLIP text encoder: the real open_clip loading path, on a tiny randomly initialised model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from lwbc.errors import LwbcError
from lwbc.text import make_text_encoder
from lwbc.text.clip import CLIP_WEIGHTS_ENV, HF_REPO

TINY = {
    "embed_dim": 16,
    "vision_cfg": {"image_size": 32, "layers": 1, "width": 32, "patch_size": 16, "head_width": 16},
    "text_cfg": {"context_length": 77, "vocab_size": 49408, "width": 32, "heads": 2, "layers": 1},
}
MODEL = "ViT-B-32-quickgelu"


@pytest.fixture(scope="module")
def tiny_clip(tmp_path_factory: pytest.TempPathFactory) -> tuple[torch.nn.Module, Path]:
    """A tiny open_clip CLIP with random weights, saved as a state_dict file."""
    import open_clip

    torch.manual_seed(0)
    model = open_clip.create_model(MODEL, pretrained=None, **TINY).eval()
    path = tmp_path_factory.mktemp("clip") / "tiny_clip.pt"
    torch.save(model.state_dict(), path)
    return model, path


@pytest.fixture(scope="module")
def encoder(tiny_clip):
    """The tiny model loaded back through lwbc's CLIP code path."""
    return make_text_encoder("clip", weights=tiny_clip[1], model_name=MODEL, model_overrides=TINY)


def test_loaded_model_reproduces_the_saved_one(tiny_clip, encoder) -> None:
    """Weights from the file must be the ones used: embeddings equal the original model's."""
    import open_clip

    model, _ = tiny_clip
    texts = ["wave the right hand", ""]
    with torch.no_grad():
        expected = model.encode_text(open_clip.get_tokenizer(MODEL)(texts), normalize=True).numpy()
    out = encoder.encode(texts)
    assert out.shape == (2, 16) and out.dtype == np.float32 and encoder.dim == 16
    np.testing.assert_allclose(out, expected, atol=1e-6)


def test_id_names_model_and_weights_hash(encoder) -> None:
    """Two ViT-B-32 weight sets embed differently, so the id must tell them apart."""
    assert encoder.id.startswith(f"clip:{MODEL}:sha256-") and len(encoder.id.split("sha256-")[1]) == 12


def test_empty_string_is_finite(encoder) -> None:
    """An empty command tokenises to start/end tokens and gives a finite unit vector."""
    out = encoder.encode([""])
    assert np.all(np.isfinite(out)) and abs(float(np.linalg.norm(out)) - 1.0) < 1e-5


def test_long_text_truncated_to_77_tokens(encoder) -> None:
    """Texts beyond the 77-token context are cut, so two long texts sharing a prefix embed equally."""
    a, b, short = encoder.encode(["jump " * 100, "jump " * 200, "jump " * 5])
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, short) and encoder.max_tokens == 77


def test_weights_from_environment_variable(tiny_clip, monkeypatch: pytest.MonkeyPatch) -> None:
    """LWBC_CLIP_WEIGHTS is honoured when no path is passed."""
    monkeypatch.setenv(CLIP_WEIGHTS_ENV, str(tiny_clip[1]))
    enc = make_text_encoder("clip", model_name=MODEL, model_overrides=TINY)
    assert enc.weights_path == tiny_clip[1]


def test_missing_weights_says_where_to_put_them(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Without weights the one error names the flag, the env var and the HF cache location."""
    from huggingface_hub import constants

    monkeypatch.delenv(CLIP_WEIGHTS_ENV, raising=False)
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path))
    with pytest.raises(LwbcError) as err:
        make_text_encoder("clip")
    msg = str(err.value)
    for part in (CLIP_WEIGHTS_ENV, str(tmp_path), HF_REPO.replace("/", "--"),
                 "never downloads", "--encoder minilm"):
        assert part in msg


def test_missing_file_is_named(tmp_path: Path) -> None:
    """A wrong weights path is reported as such, not as a loader traceback."""
    with pytest.raises(LwbcError, match=r"nope\.pt: CLIP weights file not found \(given by the weights argument\)"):
        make_text_encoder("clip", weights=tmp_path / "nope.pt")


def test_wrong_file_is_rejected(tmp_path: Path) -> None:
    """A file that is not an open_clip checkpoint fails with one clear message."""
    bad = tmp_path / "bad.pt"
    torch.save({"weight": torch.zeros(3)}, bad)
    with pytest.raises(LwbcError, match=f"bad.pt: not an open_clip {MODEL} checkpoint"):
        make_text_encoder("clip", weights=bad, model_name=MODEL, model_overrides=TINY)
