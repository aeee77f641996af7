"""CVAE and MLP students: shapes, inference determinism, sampling, KL, gradients, history, policy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lwbc.errors import LwbcError
from lwbc.policies.checkpoint import make_contract, make_meta
from lwbc.policies.students import (
    CvaeStudent,
    HistoryBuffer,
    StudentCfg,
    StudentPolicy,
    kl_divergence,
    make_student,
    make_student_cfg,
    num_params,
)
from lwbc.text.encoders import HashingEncoder

D = 32


def _inputs(batch: int = 4, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(batch, 20, 90, generator=g), torch.randn(batch, D, generator=g), torch.randn(batch, 90, generator=g)


def _cvae(seed: int = 0) -> CvaeStudent:
    torch.manual_seed(seed)
    return make_student(make_student_cfg("cvae", "compact", D)).eval()  # type: ignore[return-value]


@pytest.mark.parametrize("arch", ["cvae", "mlp"])
def test_output_shapes(arch: str) -> None:
    """Both students map (history, text, obs) to 27 raw actions per world."""
    torch.manual_seed(0)
    net = make_student(make_student_cfg(arch, "compact", D))
    assert net(*_inputs(5)).shape == (5, 27)


def test_cvae_latent_shapes() -> None:
    """The encoder gives a 128-d mean and log-variance as in the paper."""
    mu, logvar = _cvae().encode(*_inputs(3)[:2])
    assert mu.shape == (3, 128) and logvar.shape == (3, 128)


def test_inference_uses_the_mean_deterministically() -> None:
    """At inference z = mu, so repeated calls agree exactly and equal decode(mu)."""
    net = _cvae()
    history, text, obs = _inputs()
    with torch.no_grad():
        a, b = net(history, text, obs), net(history, text, obs)
        mu, _ = net.encode(history, text)
        torch.testing.assert_close(a, b, rtol=0, atol=0)
        torch.testing.assert_close(a, net.decode(mu, obs))
        torch.testing.assert_close(net.encode_mean(history, text), mu)


def test_training_samples_differ() -> None:
    """sample=True draws z from q(z|.), so two draws differ from each other and from the mean."""
    net = _cvae()
    history, text, obs = _inputs()
    torch.manual_seed(1)
    with torch.no_grad():
        s1, s2, mean = net(history, text, obs, sample=True), net(history, text, obs, sample=True), net(history, text, obs)
    assert not torch.allclose(s1, s2) and not torch.allclose(s1, mean)


def test_kl_zero_for_standard_normal_posterior() -> None:
    """KL(N(0, I) || N(0, I)) = 0: the regulariser must not push an already-prior posterior."""
    zeros = torch.zeros(3, 128)
    torch.testing.assert_close(kl_divergence(zeros, zeros), torch.zeros(3))


def test_kl_matches_torch_distributions() -> None:
    """The closed form agrees with torch.distributions on arbitrary Gaussians."""
    g = torch.Generator().manual_seed(0)
    mu, logvar = torch.randn(4, 8, generator=g), torch.randn(4, 8, generator=g)
    q = torch.distributions.Normal(mu, torch.exp(0.5 * logvar))
    p = torch.distributions.Normal(torch.zeros_like(mu), torch.ones_like(mu))
    torch.testing.assert_close(kl_divergence(mu, logvar), torch.distributions.kl_divergence(q, p).sum(-1))
    assert CvaeStudent.kl is kl_divergence


def test_gradient_reaches_every_parameter() -> None:
    """The reparameterisation lets the BC + KL loss train encoder, both heads and decoder."""
    net = _cvae().train()
    history, text, obs = _inputs()
    actions, mu, logvar = net.forward_train(history, text, obs)
    loss = actions.square().mean() + 1e-3 * kl_divergence(mu, logvar).mean()
    loss.backward()
    missing = [n for n, p in net.named_parameters() if p.grad is None or not torch.any(p.grad != 0)]
    assert missing == []


def test_normaliser_is_applied_inside_the_module() -> None:
    """Observation statistics live in the module (and so in checkpoints and ONNX)."""
    net = _cvae()
    history, text, obs = _inputs()
    with torch.no_grad():
        before = net(history, text, obs)
        net.train()
        net.update_normalization(torch.cat([history.reshape(-1, 90), obs]) * 3.0 + 1.0)
        net.eval()
        after = net(history, text, obs)
    assert net.obs_normalizer.count.item() == 4 * 21 and not torch.allclose(before, after)
    assert "obs_normalizer._mean" in net.state_dict()


@pytest.mark.parametrize("arch", ["cvae", "mlp"])
def test_text_is_standardised_by_the_captions_statistics(arch: str) -> None:
    """Two commands that share 95 % of their embedding must reach the network as different inputs:
    after fitting on a family of captions, each dimension enters at unit scale around the family's mean."""
    torch.manual_seed(0)
    net = make_student(make_student_cfg(arch, "compact", D)).train()
    common = torch.nn.functional.normalize(torch.randn(D), dim=0)
    texts = torch.nn.functional.normalize(common + 0.05 * torch.randn(64, D), dim=-1)  # near-identical captions
    net.update_normalization(torch.randn(64, 90), texts)
    net.eval()
    standardised = net.text_normalizer(texts)
    assert standardised.mean(0).abs().max() < 1e-4
    assert torch.allclose(standardised.std(0, unbiased=False), torch.ones(D), atol=0.35)  # eps 0.01 on std ~0.05
    assert (standardised[0] - standardised[1]).norm() > 10 * (texts[0] - texts[1]).norm()
    assert "text_normalizer._mean" in net.state_dict()


def test_a_student_written_before_text_standardisation_loads_without_it() -> None:
    """An arch dict without the key is an older checkpoint's: the text enters as it is."""
    cfg = make_student_cfg("cvae", "compact", D)
    assert cfg.text_normalization
    old = {k: v for k, v in cfg.to_dict().items() if k != "text_normalization"}
    net = make_student(StudentCfg.from_dict(old))
    assert isinstance(net.text_normalizer, torch.nn.Identity)
    assert not any(k.startswith("text_normalizer") for k in net.state_dict())


@pytest.mark.parametrize(("arch", "preset", "expected"), [
    ("cvae", "paper", 10_021_147), ("mlp", "paper", 10_224_667),
    ("cvae", "compact", 1_522_459), ("mlp", "compact", 1_523_995),
])
def test_documented_parameter_counts(arch: str, preset: str, expected: int) -> None:
    """The widths are what the docs state, and the MLP baseline's capacity matches the CVAE's."""
    assert num_params(make_student(make_student_cfg(arch, preset, 384))) == expected


def test_paper_cvae_widths() -> None:
    """The paper preset is encoder 2048-1024-512, latent 128, decoder 512-1024-2048."""
    cfg = make_student_cfg("cvae", "paper", 512)
    assert (cfg.encoder_hidden, cfg.latent_dim, cfg.decoder_hidden) == ((2048, 1024, 512), 128, (512, 1024, 2048))
    assert make_student_cfg("cvae", "compact", 512, latent_dim=64).preset == "custom"


def test_unknown_preset_lists_valid() -> None:
    """A wrong --preset names the valid presets."""
    with pytest.raises(LwbcError, match="unknown width preset 'huge'; valid: paper, compact"):
        make_student_cfg("cvae", "huge")


def test_history_fills_on_reset_then_samples_every_fifth_step() -> None:
    """History is 10 Hz at 50 Hz control, oldest first, and starts filled with the first observation."""
    buf = HistoryBuffer(steps=4, obs_dim=1, stride=5)
    changed = [bool(buf.push(np.full((1, 1), float(t), np.float32))[0]) for t in range(11)]
    assert changed == [True, False, False, False, False, True, False, False, False, False, True]
    np.testing.assert_array_equal(buf.array[0, :, 0], [0.0, 0.0, 5.0, 10.0])
    buf.reset([0])
    buf.push(np.full((1, 1), 42.0, np.float32))
    np.testing.assert_array_equal(buf.array[0, :, 0], [42.0] * 4)


def test_history_resets_only_the_named_worlds() -> None:
    """Resetting one world leaves the others' history intact."""
    buf = HistoryBuffer(steps=2, obs_dim=1, stride=1)
    buf.push(np.array([[1.0], [2.0]], np.float32))
    buf.reset([1])
    buf.push(np.array([[3.0], [4.0]], np.float32))
    np.testing.assert_array_equal(buf.array[:, :, 0], [[1.0, 3.0], [4.0, 4.0]])


def test_reset_before_first_step_and_bad_ids() -> None:
    """Evaluation may reset before the first act; ids outside the batch are named, not an IndexError."""
    buf = HistoryBuffer(steps=2, obs_dim=1, stride=1)
    buf.reset([0, 1, 2])
    buf.push(np.zeros((3, 1), np.float32))
    with pytest.raises(LwbcError, match=r"world ids must be in \[0, 3\), got 1..7"):
        buf.reset([1, 7])


def test_history_state_round_trip_continues_identically() -> None:
    """A restored history (exact training resume) samples and resets exactly like the original."""
    rng = np.random.default_rng(0)
    a = HistoryBuffer(steps=3, obs_dim=2, stride=5)
    for _ in range(7):
        a.push(rng.standard_normal((2, 2)).astype(np.float32))
    a.reset([1])
    b = HistoryBuffer(steps=3, obs_dim=2, stride=5)
    b.set_state(a.get_state())
    for _ in range(6):
        obs = rng.standard_normal((2, 2)).astype(np.float32)
        np.testing.assert_array_equal(a.push(obs), b.push(obs))
        np.testing.assert_array_equal(a.array, b.array)


def test_history_state_is_a_copy() -> None:
    """Later pushes do not change a state already taken, so a saved snapshot stays what it was."""
    buf = HistoryBuffer(steps=2, obs_dim=1, stride=1)
    buf.push(np.ones((1, 1), np.float32))
    state = buf.get_state()
    buf.push(np.full((1, 1), 5.0, np.float32))
    np.testing.assert_array_equal(state["array"][0, :, 0], [1.0, 1.0])
    assert state["count"].tolist() == [1]


def test_history_set_state_rejects_other_shapes() -> None:
    """A history saved with another length or observation size fails with the expected shapes named."""
    buf = HistoryBuffer(steps=2, obs_dim=1, stride=1)
    other = HistoryBuffer(steps=3, obs_dim=1, stride=1)
    other.push(np.zeros((2, 1), np.float32))
    with pytest.raises(LwbcError, match=r"expected \(N, 2, 1\), \(N,\), \(N,\)"):
        buf.set_state(other.get_state())
    with pytest.raises(LwbcError, match="lacks 'fresh'"):
        buf.set_state({"array": np.zeros((1, 2, 1)), "count": np.zeros(1)})


def _policy(reuse: bool) -> StudentPolicy:
    enc = HashingEncoder(D)
    net = _cvae()
    return StudentPolicy(net, make_meta("cvae", net.cfg.to_dict(), make_contract(), enc), encoder=enc,
                         reuse_latent=reuse)


def test_latent_reuse_is_exact() -> None:
    """Skipping the encoder between 10 Hz history updates gives the actions of a full pass.

    Only float rounding may differ, when a subset of worlds is re-encoded as a smaller batch.
    """
    fast, full = _policy(True), _policy(False)
    rng = np.random.default_rng(0)
    for t in range(12):
        texts = ["wave", "walk forward", "wave"] if t < 7 else ["wave", "jump", "wave"]
        obs = {"proprio": rng.standard_normal((3, 90)).astype(np.float32), "text": texts}
        np.testing.assert_allclose(fast.act(obs), full.act(obs), rtol=0, atol=1e-6)
        np.testing.assert_allclose(fast.latent(), full.latent(), rtol=0, atol=1e-6)


def test_policy_returns_home_plus_scaled_actions() -> None:
    """act() gives absolute PD targets: the contract's offset plus scale times the raw output."""
    pol = _policy(True)
    obs = {"proprio": np.zeros((2, 90), np.float32), "text_emb": np.full((2, D), D ** -0.5, np.float32)}
    targets = pol.act(obs)
    with torch.no_grad():
        raw = pol.module(torch.zeros(2, 20, 90), torch.from_numpy(obs["text_emb"]), torch.zeros(2, 90)).numpy()
    np.testing.assert_allclose(targets, pol.contract.to_targets(raw), atol=1e-6)
    np.testing.assert_allclose(pol.contract.to_targets(np.zeros(27)), pol.contract.action_offset_rad, atol=1e-7)


def test_policy_needs_text_or_embedding() -> None:
    """A student without a command fails with the keys it accepts."""
    with pytest.raises(LwbcError, match=r"needs obs\['text_emb'\] or obs\['text'\]"):
        _policy(True).act({"proprio": np.zeros((1, 90), np.float32)})
