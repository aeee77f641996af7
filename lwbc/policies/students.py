"""The language-conditioned students: the paper's CVAE and an MLP baseline, plus their Policy.

Inputs (both archs): ``history`` (B, 20, 90), the proprio observation o sampled at 10 Hz over
2 s, oldest first; ``text_emb`` (B, D), the command's embedding; ``obs`` (B, 90), the current
o_t. Output: raw actions (B, 27) (joint targets = home + scale * raw, see the contract).
One empirical normaliser (rsl-rl's ``EmpiricalNormalization``, running mean / std) is applied
inside the module to every proprio vector, history and current alike, so exports include it.
Activations are ELU throughout, as in the rsl-rl policies the teacher comes from.

CVAE (paper): encoder MLP over [flattened history ‖ text] with hidden layers
``encoder_hidden``, then two linear heads, mu and log-variance (log sigma^2) in R^latent;
decoder MLP over [z ‖ o_t] with hidden layers ``decoder_hidden``. ``sample=True`` draws
z = mu + sigma * eps (training); otherwise z = mu and the log-variance head is skipped.

MLP baseline: one MLP over [flattened history ‖ text ‖ o_t]. The current o_t is included
because the newest history sample can be up to 80 ms old; without it the baseline would lose to
the CVAE on staleness rather than on architecture. Its widths mirror the CVAE's encoder and
decoder around a 512 (paper) / 128 (compact) bottleneck so the capacities match:

=========  ==================================================  =========================
preset     CVAE (encoder | latent | decoder)                   MLP hidden
=========  ==================================================  =========================
paper      2048-1024-512 | 128 | 512-1024-2048                 2048-1024-512-512-1024-2048
compact    512-256-128 | 128 | 128-256-512                     512-256-128-128-256-512
=========  ==================================================  =========================

Parameter counts with MiniLM (D = 384) / CLIP (D = 512): CVAE paper 10,021,147 / 10,283,291;
MLP paper 10,224,667 / 10,486,811; CVAE compact 1,522,459 / 1,587,995; MLP compact
1,523,995 / 1,589,531 (``num_params``; checked by the tests). Compact keeps the 128-d latent so
latent analyses compare across presets.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace
from typing import Any, ClassVar

import numpy as np
import torch
from rsl_rl.modules import MLP, EmpiricalNormalization
from rsl_rl.utils import resolve_nn_activation
from torch import nn

from lwbc.errors import LwbcError, choices_message
from lwbc.policies.contract import PolicyContract, check_keys, contract_of
from lwbc.sim.layout import NUM_ACTIONS, PROPRIO_LAYOUT, STUDENT_HISTORY_STEPS, size
from lwbc.sim.observations import HistoryBuffer
from lwbc.text.encoders import TextEncoder, check_encoder_matches

STUDENT_ARCHS: tuple[str, ...] = ("cvae", "mlp")
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "cvae": {
        "paper": {"encoder_hidden": (2048, 1024, 512), "decoder_hidden": (512, 1024, 2048), "latent_dim": 128},
        "compact": {"encoder_hidden": (512, 256, 128), "decoder_hidden": (128, 256, 512), "latent_dim": 128},
    },
    "mlp": {
        "paper": {"hidden": (2048, 1024, 512, 512, 1024, 2048)},
        "compact": {"hidden": (512, 256, 128, 128, 256, 512)},
    },
}
PRESET_NAMES: tuple[str, ...] = ("paper", "compact")


@dataclass(frozen=True)
class StudentCfg:
    """Architecture of a student network (stored as the checkpoint's ``arch``)."""

    arch: str
    """``cvae`` or ``mlp``."""
    preset: str
    """Width preset the sizes came from (``paper``, ``compact`` or ``custom``)."""
    text_dim: int
    """Text embedding size D."""
    obs_dim: int = size(PROPRIO_LAYOUT)
    """Proprio observation size (90)."""
    history_steps: int = STUDENT_HISTORY_STEPS
    """History length (20 samples at 10 Hz)."""
    num_actions: int = NUM_ACTIONS
    """Output size (27)."""
    encoder_hidden: tuple[int, ...] = ()
    """CVAE encoder hidden widths."""
    decoder_hidden: tuple[int, ...] = ()
    """CVAE decoder hidden widths."""
    latent_dim: int = 0
    """CVAE latent size."""
    hidden: tuple[int, ...] = ()
    """MLP hidden widths."""
    activation: str = "elu"
    """Activation between layers (an rsl-rl activation name)."""
    text_normalization: bool = False
    """Standardise the text embedding per dimension (running mean / std of the captions trained
    on) before it enters the network. An L2-normalised 384-d sentence embedding has components of
    about 0.05 and paraphrase families share most of their direction (cosine 0.95 between "turns
    to the left" and "turns to the right"), against 1,800 unit-scale history inputs: the command
    is a whisper the network must learn to amplify. New students standardise it
    (:func:`make_student_cfg`); checkpoints written before this key load as False."""

    def __post_init__(self) -> None:
        if self.arch not in STUDENT_ARCHS:
            raise LwbcError(choices_message("student arch", self.arch, STUDENT_ARCHS))
        if min(self.text_dim, self.obs_dim, self.history_steps, self.num_actions) < 1:
            raise LwbcError(f"student sizes must be >= 1: text_dim={self.text_dim}, obs_dim={self.obs_dim}, "
                            f"history_steps={self.history_steps}, num_actions={self.num_actions}")
        widths = (self.encoder_hidden, self.decoder_hidden) if self.arch == "cvae" else (self.hidden,)
        if any(not w or min(w) < 1 for w in widths) or (self.arch == "cvae" and self.latent_dim < 1):
            raise LwbcError(f"{self.arch} widths must be non-empty and positive: {asdict(self)}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (tuples become lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "student arch") -> StudentCfg:
        """Inverse of :meth:`to_dict`; unknown keys raise naming ``source`` and the valid keys."""
        kw = check_keys(cls, data, source)
        for key in ("encoder_hidden", "decoder_hidden", "hidden"):
            if key in kw:
                kw[key] = tuple(int(x) for x in kw[key])
        return cls(**kw)


def make_student_cfg(arch: str, preset: str = "paper", text_dim: int = 384, **overrides: Any) -> StudentCfg:
    """The ``arch`` network at a width ``preset``; any override of a width marks it ``custom``."""
    if arch not in PRESETS:
        raise LwbcError(choices_message("student arch", arch, STUDENT_ARCHS))
    if preset not in PRESETS[arch]:
        raise LwbcError(choices_message("width preset", preset, PRESET_NAMES))
    cfg = StudentCfg(arch=arch, preset=preset, text_dim=text_dim, text_normalization=True,
                     **PRESETS[arch][preset])
    if overrides:
        widths = {"encoder_hidden", "decoder_hidden", "latent_dim", "hidden"}
        tag = {"preset": "custom"} if widths & set(overrides) else {}
        cfg = replace(cfg, **{k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}, **tag)
    return cfg


def kl_divergence(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(mu, diag(exp(logvar))) || N(0, I)) per sample, summed over the latent: shape (B,)."""
    return 0.5 * torch.sum(mu.square() + logvar.exp() - 1.0 - logvar, dim=-1)


def make_text_normalizer(cfg: StudentCfg) -> nn.Module:
    """The text embedding's standardiser (rsl-rl's running normaliser), or identity when off."""
    return EmpiricalNormalization(cfg.text_dim) if cfg.text_normalization else nn.Identity()


def update_normalizers(module: nn.Module, proprio: torch.Tensor, text_emb: torch.Tensor | None) -> None:
    """Fold proprio vectors (..., obs_dim) and text embeddings (..., text_dim) into a student's
    normalisers; the text one only when the student standardises text."""
    cfg = module.cfg
    module.obs_normalizer.update(proprio.reshape(-1, cfg.obs_dim))
    if text_emb is not None and isinstance(module.text_normalizer, EmpiricalNormalization):
        module.text_normalizer.update(text_emb.reshape(-1, cfg.text_dim))


class CvaeStudent(nn.Module):
    """The paper's CVAE student (see the module docstring)."""

    kind: ClassVar[str] = "cvae"

    def __init__(self, cfg: StudentCfg) -> None:
        super().__init__()
        if cfg.arch != "cvae":
            raise LwbcError(f"CvaeStudent needs a cvae config, got arch {cfg.arch!r}")
        self.cfg = cfg
        self.obs_normalizer = EmpiricalNormalization(cfg.obs_dim)
        self.text_normalizer = make_text_normalizer(cfg)
        enc_in = cfg.history_steps * cfg.obs_dim + cfg.text_dim
        *trunk, last = cfg.encoder_hidden
        self.encoder = (MLP(enc_in, last, list(trunk), cfg.activation, last_activation=cfg.activation)
                        if trunk else nn.Sequential(nn.Linear(enc_in, last), resolve_nn_activation(cfg.activation)))
        self.mu_head = nn.Linear(last, cfg.latent_dim)
        self.logvar_head = nn.Linear(last, cfg.latent_dim)
        self.decoder = MLP(cfg.latent_dim + cfg.obs_dim, cfg.num_actions, list(cfg.decoder_hidden), cfg.activation)

    kl = staticmethod(kl_divergence)

    def _features(self, history: torch.Tensor, text_emb: torch.Tensor) -> torch.Tensor:
        h = self.obs_normalizer(history).flatten(1)
        return self.encoder(torch.cat([h, self.text_normalizer(text_emb)], dim=-1))

    def encode(self, history: torch.Tensor, text_emb: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mu, logvar) of q(z | history, text), each (B, latent)."""
        f = self._features(history, text_emb)
        return self.mu_head(f), self.logvar_head(f)

    def encode_mean(self, history: torch.Tensor, text_emb: torch.Tensor) -> torch.Tensor:
        """mu only: the inference path, skipping the log-variance head."""
        return self.mu_head(self._features(history, text_emb))

    def decode(self, z: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """Raw actions (B, 27) from a latent and the current proprio observation."""
        return self.decoder(torch.cat([z, self.obs_normalizer(obs)], dim=-1))

    def forward(self, history: torch.Tensor, text_emb: torch.Tensor, obs: torch.Tensor,
                sample: bool = False) -> torch.Tensor:
        """Raw actions; z is sampled with the reparameterisation trick when ``sample``, else mu."""
        if not sample:
            return self.decode(self.encode_mean(history, text_emb), obs)
        return self.forward_train(history, text_emb, obs)[0]

    def forward_train(self, history: torch.Tensor, text_emb: torch.Tensor,
                      obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(actions from a sampled z, mu, logvar): what the distillation loss needs."""
        mu, logvar = self.encode(history, text_emb)
        z = mu + torch.exp(0.5 * logvar) * torch.randn_like(mu)
        return self.decode(z, obs), mu, logvar

    def update_normalization(self, proprio: torch.Tensor, text_emb: torch.Tensor | None = None) -> None:
        """Fold a batch of proprio vectors (..., 90), and of the text embeddings acted on, into the
        running means / stds (training mode only)."""
        update_normalizers(self, proprio, text_emb)


class MlpStudent(nn.Module):
    """The MLP baseline: [history ‖ text ‖ o_t] -> raw actions."""

    kind: ClassVar[str] = "mlp"

    def __init__(self, cfg: StudentCfg) -> None:
        super().__init__()
        if cfg.arch != "mlp":
            raise LwbcError(f"MlpStudent needs an mlp config, got arch {cfg.arch!r}")
        self.cfg = cfg
        self.obs_normalizer = EmpiricalNormalization(cfg.obs_dim)
        self.text_normalizer = make_text_normalizer(cfg)
        in_dim = (cfg.history_steps + 1) * cfg.obs_dim + cfg.text_dim
        self.mlp = MLP(in_dim, cfg.num_actions, list(cfg.hidden), cfg.activation)

    def forward(self, history: torch.Tensor, text_emb: torch.Tensor, obs: torch.Tensor,
                sample: bool = False) -> torch.Tensor:
        """Raw actions (B, 27); ``sample`` is accepted for interface parity and ignored."""
        h = self.obs_normalizer(history).flatten(1)
        return self.mlp(torch.cat([h, self.text_normalizer(text_emb), self.obs_normalizer(obs)], dim=-1))

    def update_normalization(self, proprio: torch.Tensor, text_emb: torch.Tensor | None = None) -> None:
        """Fold a batch of proprio vectors (..., 90), and of the text embeddings acted on, into the
        running means / stds (training mode only)."""
        update_normalizers(self, proprio, text_emb)


def make_student(cfg: StudentCfg) -> CvaeStudent | MlpStudent:
    """A randomly initialised student network for ``cfg``."""
    return CvaeStudent(cfg) if cfg.arch == "cvae" else MlpStudent(cfg)


def num_params(module: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


class StudentPolicyBase:
    """Policy plumbing shared by the torch and ONNX students: inputs, text, history, targets.

    ``act(obs)`` reads ``proprio`` (N, 90) and ``text_emb`` (N, D) or ``text`` (N strings, or
    one string for all worlds; needs an attached encoder). The history is kept here from
    successive ``proprio`` unless ``obs["history"]`` (N, 20, 90) is given, which then wins.
    """

    input_keys: tuple[str, ...] = ("proprio", "text_emb|text", "history?")

    def __init__(self, meta: Mapping[str, Any], encoder: TextEncoder | None = None) -> None:
        self.meta = dict(meta)
        self.kind = str(meta["kind"])
        self.contract: PolicyContract = contract_of(meta)
        self.encoder: TextEncoder | None = None
        if encoder is not None:
            self.attach_encoder(encoder)
        arch = meta["arch"]
        self.text_dim, self.obs_dim = int(arch["text_dim"]), int(arch["obs_dim"])
        self.history = HistoryBuffer(int(arch["history_steps"]), self.obs_dim, self.contract.history_stride)
        self._latent: np.ndarray | None = None

    def attach_encoder(self, encoder: TextEncoder) -> None:
        """Let ``act`` take ``obs["text"]``; the encoder must be the one the policy was trained with."""
        check_encoder_matches(self.meta, encoder)
        self.encoder = encoder

    def reset(self, world_ids: np.ndarray | list[int] | None = None) -> None:
        """Restart the history (and cached latent) of the given worlds (all when None)."""
        self.history.reset(world_ids)

    def latent(self) -> np.ndarray | None:
        """CVAE: mu used at the last ``act`` (N, latent); MLP: None."""
        return None if self._latent is None else self._latent.copy()

    def _array(self, obs: Mapping[str, Any], key: str, shape: tuple[int, ...]) -> np.ndarray:
        if key not in obs:
            raise LwbcError(f"{self.kind} policy: observation {key!r} missing; given: {', '.join(obs)}")
        arr = np.asarray(obs[key], np.float32)
        if arr.shape[1:] != shape:
            raise LwbcError(f"{self.kind} policy: {key!r} has shape {arr.shape}, expected (N, "
                            f"{', '.join(map(str, shape))})")
        return arr

    def _text_emb(self, obs: Mapping[str, Any], n: int) -> np.ndarray:
        if "text_emb" in obs:
            emb = self._array(obs, "text_emb", (self.text_dim,))
        elif "text" in obs:
            if self.encoder is None:
                raise LwbcError(f"{self.kind} policy: obs['text'] needs a text encoder (attach_encoder) "
                                "or pass obs['text_emb']")
            texts = [obs["text"]] if isinstance(obs["text"], str) else list(obs["text"])
            emb = self.encoder.encode(texts)
        else:
            raise LwbcError(f"{self.kind} policy: needs obs['text_emb'] or obs['text']; given: {', '.join(obs)}")
        if emb.shape[0] == 1 and n > 1:
            emb = np.broadcast_to(emb, (n, emb.shape[1]))
        if emb.shape[0] != n:
            raise LwbcError(f"{self.kind} policy: {emb.shape[0]} text embeddings for {n} worlds")
        return emb

    def act(self, obs: Mapping[str, Any]) -> np.ndarray:
        """Joint PD targets (rad), float32 (N, 27)."""
        proprio = self._array(obs, "proprio", (self.obs_dim,))
        changed = self.history.push(proprio)
        if "history" in obs:
            history = self._array(obs, "history", (self.history.steps, self.obs_dim))
            changed = np.ones(proprio.shape[0], bool)
        else:
            history = self.history.array
        targets, self._latent = self._infer(history, self._text_emb(obs, proprio.shape[0]), proprio, changed)
        return targets

    def _infer(self, history: np.ndarray, text_emb: np.ndarray, proprio: np.ndarray,
               changed: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(joint targets, latent or None); ``changed`` marks worlds whose history moved this step."""
        raise NotImplementedError


class StudentPolicy(StudentPolicyBase):
    """A torch student as a Policy.

    CVAE speed-up, without approximation: mu depends only on (history, text), and the history
    changes at 10 Hz, so mu is recomputed only for worlds whose history or text changed since
    the last step; on the other four of five control steps only the decoder runs. (Re-encoding
    a subset of worlds as a smaller batch may round differently in the last float bit.) After changing the
    module's weights call ``reset()`` (or pass ``reuse_latent=False``).
    """

    def __init__(self, module: CvaeStudent | MlpStudent, meta: Mapping[str, Any],
                 encoder: TextEncoder | None = None, reuse_latent: bool = True) -> None:
        super().__init__(meta, encoder)
        self.module = module.eval()
        self.reuse_latent = reuse_latent
        self._mu: torch.Tensor | None = None
        self._mu_text: np.ndarray | None = None

    def reset(self, world_ids: np.ndarray | list[int] | None = None) -> None:
        """Restart history and forget the cached latent of the given worlds (all when None)."""
        super().reset(world_ids)
        if world_ids is None:
            self._mu = self._mu_text = None

    @torch.inference_mode()
    def act_latent_blend(self, proprio: np.ndarray, emb_a: np.ndarray, emb_b: np.ndarray,
                         alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """CVAE: joint targets decoded from z = (1 - alpha) mu(history, a) + alpha mu(history, b) per
        world (the latent interpolation experiment), the history advanced as :meth:`act` does;
        returns (targets (N, 27), z (N, latent))."""
        if not isinstance(self.module, CvaeStudent):
            raise LwbcError(f"{self.kind} policy: latent blending needs a CVAE student")
        proprio = np.ascontiguousarray(proprio, np.float32)
        self.history.push(proprio)
        w = torch.from_numpy(np.asarray(alpha, np.float32).reshape(-1, 1))
        h = torch.from_numpy(self.history.array)
        mu_a = self.module.encode_mean(h, torch.from_numpy(np.ascontiguousarray(emb_a, np.float32)))
        mu_b = self.module.encode_mean(h, torch.from_numpy(np.ascontiguousarray(emb_b, np.float32)))
        z = (1.0 - w) * mu_a + w * mu_b
        raw = self.module.decode(z, torch.from_numpy(proprio)).numpy()
        return self.contract.to_targets(raw), z.numpy()

    @torch.inference_mode()
    def _infer(self, history: np.ndarray, text_emb: np.ndarray, proprio: np.ndarray,
               changed: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        obs_t = torch.from_numpy(proprio)
        if not isinstance(self.module, CvaeStudent):
            raw = self.module(torch.from_numpy(history), torch.from_numpy(np.ascontiguousarray(text_emb)), obs_t)
            return self.contract.to_targets(raw.numpy()), None
        n = proprio.shape[0]
        if self._mu is None or self._mu.shape[0] != n or self._mu_text is None or not self.reuse_latent:
            redo = np.ones(n, bool)
            self._mu = torch.zeros(n, self.module.cfg.latent_dim)
            self._mu_text = np.array(text_emb, np.float32)
        else:
            redo = changed | np.any(self._mu_text != text_emb, axis=1)
        if redo.all():
            self._mu = self.module.encode_mean(torch.from_numpy(history), torch.from_numpy(np.ascontiguousarray(text_emb)))
        elif redo.any():
            idx = torch.from_numpy(np.flatnonzero(redo))
            self._mu[idx] = self.module.encode_mean(torch.from_numpy(history[redo]),
                                                    torch.from_numpy(np.ascontiguousarray(text_emb[redo])))
        self._mu_text[redo] = text_emb[redo]
        raw = self.module.decode(self._mu, obs_t)
        return self.contract.to_targets(raw.numpy()), self._mu.numpy()
