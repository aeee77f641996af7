"""The paper's text encoder: the open_clip ViT-B-32 text tower (512-d), from local weights only.

Weights are looked up, in order: the ``weights`` argument (Python API), the
``LWBC_CLIP_WEIGHTS`` environment variable, then the Hugging Face cache (``HF_HUB_CACHE``) entry
of OpenAI's ViT-B-32 as open_clip publishes it. Nothing is ever downloaded; without weights
one :class:`~lwbc.errors.LwbcError` says where to put them.

The default model name is ``ViT-B-32-quickgelu`` because OpenAI's weights were trained with
QuickGELU; pass ``model_name="ViT-B-32"`` for LAION / DataComp weights trained with GELU.

Tokenisation is open_clip's own byte-pair tokenizer (its vocabulary ships inside the open_clip
package): texts longer than the context (77 tokens, start and end tokens included) are cut and
end with the end-of-text token; the empty string encodes ``[SOT] [EOT]``. The embedding is the
text tower's projected end-of-text feature, L2-normalised as CLIP compares it.

The encoder's id names the model and the first 12 hex digits of the weights file's SHA-256,
because two ViT-B-32 checkpoints (OpenAI, LAION) produce unrelated embedding spaces.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

import numpy as np

from lwbc.errors import LwbcError
from lwbc.text.base import DEFAULT_CACHE_SIZE, TextEncoder

CLIP_WEIGHTS_ENV = "LWBC_CLIP_WEIGHTS"
DEFAULT_CLIP_MODEL = "ViT-B-32-quickgelu"
HF_REPO = "timm/vit_base_patch32_clip_224.openai"
HF_FILENAMES = ("open_clip_model.safetensors", "open_clip_pytorch_model.bin")


def _hf_cache_dir() -> Path:
    from huggingface_hub import constants

    return Path(constants.HF_HUB_CACHE)


def _from_hf_cache() -> Path | None:
    """The cached OpenAI ViT-B-32 file, if any (``try_to_load_from_cache`` never uses the network)."""
    from huggingface_hub import try_to_load_from_cache

    for filename in HF_FILENAMES:
        found = try_to_load_from_cache(HF_REPO, filename)
        if isinstance(found, str) and os.path.isfile(found):
            return Path(found)
    return None


def missing_weights_message() -> str:
    """Where CLIP weights may be put (the text of the error raised when none are found)."""
    cache = _hf_cache_dir() / f"models--{HF_REPO.replace('/', '--')}" / "snapshots" / "<revision>"
    return (
        "CLIP text encoder weights not found (lwbc never downloads them). Put an open_clip ViT-B-32 "
        f"checkpoint ({' or '.join(HF_FILENAMES)} from https://huggingface.co/{HF_REPO}) on disk and "
        f"set {CLIP_WEIGHTS_ENV}=PATH, or place it in the Hugging Face cache as {cache}/{HF_FILENAMES[0]}; "
        "or use --encoder minilm (the offline default)")


def resolve_clip_weights(weights: str | os.PathLike[str] | None = None) -> Path:
    """The weights file to load: the argument, else ``$LWBC_CLIP_WEIGHTS``, else the HF cache."""
    for source, value in (("the weights argument", weights), (CLIP_WEIGHTS_ENV, os.environ.get(CLIP_WEIGHTS_ENV))):
        if value:
            path = Path(value).expanduser()
            if not path.is_file():
                raise LwbcError(f"{path}: CLIP weights file not found (given by {source})")
            return path
    cached = _from_hf_cache()
    if cached is None:
        raise LwbcError(missing_weights_message())
    return cached


def _sha256_prefix(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()[:12]


class ClipEncoder(TextEncoder):
    """open_clip text tower from a local weights file; ``model_overrides`` edit the model config."""

    def __init__(self, weights: str | os.PathLike[str] | None = None, model_name: str = DEFAULT_CLIP_MODEL,
                 model_overrides: dict[str, Any] | None = None, batch_size: int = 64,
                 cache_size: int = DEFAULT_CACHE_SIZE) -> None:
        super().__init__(cache_size)
        path = resolve_clip_weights(weights)
        os.environ.setdefault("HF_HUB_OFFLINE", "1")
        import open_clip
        import torch

        if model_name not in open_clip.list_models():
            raise LwbcError(f"unknown open_clip model {model_name!r}; ViT-B-32 variants: "
                            f"{', '.join(m for m in open_clip.list_models() if m.startswith('ViT-B-32'))}")
        try:
            # open_clip's own loader (strict): a file for another architecture fails here.
            # An absolute path can never be mistaken for a pretrained tag (which would download).
            model = open_clip.create_model(model_name, pretrained=str(path.resolve()), device="cpu",
                                           weights_only=True, **(model_overrides or {}))
        except (RuntimeError, ValueError, KeyError, OSError) as err:
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise LwbcError(f"{path}: not an open_clip {model_name} checkpoint ({first[:300]})") from err
        # Only the text tower is used; dropping the image tower frees most of the memory.
        model.visual = torch.nn.Identity()
        self._model = model.eval()
        self._torch = torch
        self._tokenizer = open_clip.get_tokenizer(model_name, context_length=model.context_length)
        self.max_tokens = int(model.context_length)
        self._batch_size = batch_size
        self.dim = int(self._encode_batch([""]).shape[1])
        self.weights_path = path
        self.id = f"clip:{model_name}:sha256-{_sha256_prefix(path)}"

    def _encode_batch(self, texts: list[str]) -> np.ndarray:
        torch = self._torch
        chunks = []
        with torch.inference_mode():
            for start in range(0, len(texts), self._batch_size):
                tokens = self._tokenizer(texts[start:start + self._batch_size])
                chunks.append(self._model.encode_text(tokens, normalize=True).float().numpy())
        return np.concatenate(chunks, axis=0)
