"""Domain randomisation of the batched simulator, as in the paper's Appendix table.

Three kinds of terms:

- *startup* (once per world, written into that world's ``MjModel`` copy): foot material
  (static/dynamic friction, restitution), link masses, base mass, joint armature, default
  joint positions;
- *reset* (every time a world resets): base linear/angular velocity, joint position scale,
  joint velocity, and a constant base torque held for the episode;
- *interval*: pushes that change the base's horizontal velocity by up to +-1 m/s in x and y
  (the paper's range), each world on its own schedule: after every push the next interval is
  drawn from ``push_interval_s``. The schedule starts when the simulator is built and runs on
  through resets (a reset neither delays nor cancels the next push), so it pushes episodes of
  any length at the rate it says; a schedule restarted at every reset never pushed an episode
  shorter than its first interval. The default interval is the paper's 10-15 s (training); the
  evaluation suites push every 1-2 s, because every built-in clip is 8 s or shorter and a push
  every 10-15 s would reach few of them: with intervals of at most 2 s every episode of 2 s or
  more is pushed at least once.

Each term is switched on by name in ``RandomizationCfg.terms`` and draws from its own random
stream, so turning one term off leaves the draws of all others unchanged.

Foot material. MuJoCo has a single sliding-friction coefficient per contact, while the paper
trained in Isaac/PhysX, whose default combine mode averages the two materials' coefficients
with the ground at 1.0. The sole capsules therefore get ``(mu_static + ground) / 2``
(0.6 to 0.8 for the paper's range; measured: below about 0.6 effective friction the G1 slips).
PhysX's dynamic friction has no MuJoCo counterpart: it is sampled and reported in the
privileged observation only. Restitution ``e`` maps to the contact's damping ratio
``zeta = -ln(e) / sqrt(pi^2 + ln(e)^2)`` (``zeta = 1`` for ``e = 0``) in ``geom_solref``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import mujoco
import numpy as np

from lwbc.errors import LwbcError, choices_message
from lwbc.robot.g1_table import BODIES

Range = tuple[float, float]

TERMS: tuple[str, ...] = (
    "reset_base_velocity", "reset_joint_pos", "reset_joint_vel", "reset_base_torque",
    "foot_material", "link_mass", "base_mass", "armature", "default_joint_pos", "push",
)
"""Every randomisation term, in the order their random streams are spawned."""

FOOT_GEOM_NAMES: tuple[str, ...] = tuple(g.name for b in BODIES for g in b.geoms if g.foot)
"""The sole capsules whose material is randomised."""

_UNSCALED = ("push_interval_s",)  # a period, not a perturbation: ``scale`` leaves it alone


@dataclass(frozen=True)
class RandomizationCfg:
    """Which randomisation terms are on and the range each draws from (uniform, per world)."""

    terms: frozenset[str] = frozenset(TERMS)
    """Terms that are on; an off term keeps the model's nominal value."""
    reset_base_lin_vel_m_per_s: Range = (-0.5, 0.5)
    """Initial base linear velocity per axis, world frame (term ``reset_base_velocity``)."""
    reset_base_ang_vel_rad_per_s: Range = (-0.5, 0.5)
    """Initial base angular velocity per axis, world frame (term ``reset_base_velocity``)."""
    reset_joint_pos_scale: Range = (0.5, 1.5)
    """Factor on each home joint angle at a home reset (term ``reset_joint_pos``)."""
    reset_joint_vel_rad_per_s: Range = (0.0, 0.0)
    """Initial joint velocities (term ``reset_joint_vel``)."""
    reset_base_torque_nm: Range = (-5.0, 5.0)
    """Constant torque on the pelvis per world axis, drawn at reset (term ``reset_base_torque``)."""
    static_friction: Range = (0.2, 0.6)
    """PhysX static friction of the soles (term ``foot_material``)."""
    dynamic_friction: Range = (0.2, 0.6)
    """PhysX dynamic friction of the soles; reported only (term ``foot_material``)."""
    restitution: Range = (0.0, 0.4)
    """Sole restitution, mapped to the contact damping ratio (term ``foot_material``)."""
    ground_friction: float = 1.0
    """Friction of the ground material in the PhysX average."""
    contact_timeconst_s: float = 0.02
    """Contact time constant of the soles' ``geom_solref``."""
    link_mass_scale: Range = (0.9, 1.1)
    """Factor on every link mass, inertia scaled alike (term ``link_mass``)."""
    base_mass_offset_kg: Range = (-1.0, 1.0)
    """Mass added to the pelvis (term ``base_mass``)."""
    armature_scale: Range = (0.8, 1.2)
    """Factor on each joint armature (term ``armature``)."""
    default_joint_pos_offset_rad: Range = (-0.05, 0.05)
    """Per-world calibration offset added to the applied PD targets (term ``default_joint_pos``)."""
    push_interval_s: Range = (10.0, 15.0)
    """Time between pushes, drawn anew after each push (term ``push``; the paper: 10-15 s)."""
    push_vel_m_per_s: Range = (-1.0, 1.0)
    """Base velocity change of a push in world x and y (term ``push``)."""

    def __post_init__(self) -> None:
        unknown = sorted(set(self.terms) - set(TERMS))
        if unknown:
            raise LwbcError(choices_message("randomisation term", unknown[0], TERMS))
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type == "Range" and not (len(value) == 2 and value[0] <= value[1]):
                raise LwbcError(f"randomisation range {f.name} must be (low, high) with low <= high, got {value}")
        positive = {"reset_joint_pos_scale": 0.0, "static_friction": 0.0, "dynamic_friction": 0.0,
                    "restitution": 0.0, "link_mass_scale": 1e-6, "armature_scale": 1e-6,
                    "push_interval_s": 1e-6}
        for name, low in positive.items():
            if getattr(self, name)[0] < low:
                raise LwbcError(f"randomisation range {name} must start at >= {low}, got {getattr(self, name)}")
        if self.restitution[1] > 1.0:
            raise LwbcError(f"restitution must lie in [0, 1], got {self.restitution}")
        if self.contact_timeconst_s <= 0 or self.ground_friction < 0:
            raise LwbcError("contact_timeconst_s must be > 0 and ground_friction >= 0")

    def on(self, term: str) -> bool:
        """Whether ``term`` is switched on."""
        return term in self.terms


def make_randomization_cfg(enabled: bool = True, scale: float = 1.0,
                           disable: tuple[str, ...] = (), **overrides: object) -> RandomizationCfg:
    """The paper's randomisation, all terms on (or all off), ranges scaled about their centre.

    ``scale`` multiplies every range's half-width (0: no spread, 2: twice the paper's), except
    the push interval. ``disable`` switches individual terms off; ``overrides`` replace fields
    after scaling.
    """
    if scale < 0:
        raise LwbcError(f"randomisation scale must be >= 0, got {scale}")
    unknown = sorted(set(disable) - set(TERMS))
    if unknown:
        raise LwbcError(choices_message("randomisation term", unknown[0], TERMS))
    base = RandomizationCfg(terms=frozenset(TERMS if enabled else ()) - frozenset(disable))
    scaled: dict[str, object] = {}
    for f in fields(base):
        if f.type == "Range" and f.name not in _UNSCALED:
            low, high = getattr(base, f.name)
            mid, half = (low + high) / 2.0, (high - low) / 2.0
            scaled[f.name] = (mid - scale * half, mid + scale * half)
    valid = [f.name for f in fields(base)]
    bad = sorted(set(overrides) - set(valid))
    if bad:
        raise LwbcError(choices_message("randomisation field", bad[0], valid))
    return replace(base, **{**scaled, **overrides})  # type: ignore[arg-type]


def randomization_cfg_from_dict(data: dict, source: str = "randomisation") -> RandomizationCfg:
    """Inverse of the configuration's JSON form (``dataclasses.asdict``, terms as a list), as
    training configurations and checkpoints store it; an unknown field is named with the valid ones."""
    valid = [f.name for f in fields(RandomizationCfg)]
    bad = sorted(set(data) - set(valid))
    if bad:
        raise LwbcError(f"{source}: " + choices_message("randomisation field", bad[0], valid))
    kw: dict[str, object] = {}
    for f in fields(RandomizationCfg):
        if f.name in data:
            value = data[f.name]
            kw[f.name] = (frozenset(value) if f.name == "terms" else
                          tuple(float(x) for x in value) if f.type == "Range" else float(value))
    return RandomizationCfg(**kw)  # type: ignore[arg-type]


def restitution_to_damping_ratio(restitution: np.ndarray | float) -> np.ndarray:
    """Damping ratio of a linear spring-damper whose bounce has coefficient of restitution ``e``."""
    e = np.asarray(restitution, dtype=np.float64)
    log_e = np.log(np.clip(e, 1e-12, None))
    zeta = -log_e / np.sqrt(math.pi**2 + log_e**2)
    return np.where(e <= 0.0, 1.0, zeta)


def combined_friction(static_friction: np.ndarray | float, ground_friction: float) -> np.ndarray:
    """MuJoCo sole friction equivalent to PhysX's average combine with the ground material."""
    return (np.asarray(static_friction, dtype=np.float64) + ground_friction) / 2.0


def term_rngs(seed: int) -> dict[str, np.random.Generator]:
    """One independent random stream per term, all derived from ``seed``."""
    children = np.random.SeedSequence(seed).spawn(len(TERMS))
    return {t: np.random.Generator(np.random.PCG64(s)) for t, s in zip(TERMS, children)}


def _uniform(rng: np.random.Generator, r: Range, shape: tuple[int, ...]) -> np.ndarray:
    return rng.uniform(r[0], r[1], size=shape) if r[1] > r[0] else np.full(shape, float(r[0]))


@dataclass
class WorldParams:
    """Per-world physical parameters after startup randomisation (leading axis: world)."""

    static_friction: np.ndarray
    """(N,) PhysX static friction; the MuJoCo sole friction is its average with the ground."""
    dynamic_friction: np.ndarray
    """(N,) PhysX dynamic friction, reported only: MuJoCo has one sliding coefficient."""
    restitution: np.ndarray
    """(N,) sole restitution."""
    link_mass_kg: np.ndarray
    """(N, nbody - 1) masses of the pelvis and every link."""
    armature: np.ndarray
    """(N, nu) joint armatures (kg m^2)."""
    joint_offset_rad: np.ndarray
    """(N, nu) calibration offsets added to the applied PD targets."""
    foot_geom_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """Ids of the sole capsules in the model."""


def foot_geom_ids(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the sole capsules."""
    try:
        return np.array([model.geom(n).id for n in FOOT_GEOM_NAMES], dtype=np.int64)
    except KeyError as error:
        raise LwbcError(f"the model lacks sole geom {error}") from None


def sample_world_params(cfg: RandomizationCfg, model: mujoco.MjModel, num_envs: int,
                        rngs: dict[str, np.random.Generator]) -> WorldParams:
    """Draw the startup terms for ``num_envs`` worlds (nominal values for terms that are off)."""
    n, nu = num_envs, model.nu
    feet = foot_geom_ids(model)
    nominal_static = 2.0 * float(model.geom_friction[feet[0], 0]) - cfg.ground_friction
    if cfg.on("foot_material"):
        rng = rngs["foot_material"]
        static = _uniform(rng, cfg.static_friction, (n,))
        dynamic = _uniform(rng, cfg.dynamic_friction, (n,))
        restitution = _uniform(rng, cfg.restitution, (n,))
    else:
        static, dynamic, restitution = np.full(n, nominal_static), np.full(n, nominal_static), np.zeros(n)
    mass = np.tile(model.body_mass[1:], (n, 1))
    if cfg.on("link_mass"):
        mass *= _uniform(rngs["link_mass"], cfg.link_mass_scale, mass.shape)
    if cfg.on("base_mass"):
        mass[:, 0] += _uniform(rngs["base_mass"], cfg.base_mass_offset_kg, (n,))
    armature = np.tile(model.dof_armature[model.nv - nu:], (n, 1))
    if cfg.on("armature"):
        armature *= _uniform(rngs["armature"], cfg.armature_scale, armature.shape)
    offset = np.zeros((n, nu))
    if cfg.on("default_joint_pos"):
        offset = _uniform(rngs["default_joint_pos"], cfg.default_joint_pos_offset_rad, (n, nu))
    return WorldParams(static, dynamic, restitution, mass, armature, offset, feet)


def apply_world_params(cfg: RandomizationCfg, base: mujoco.MjModel, models: list[mujoco.MjModel],
                       params: WorldParams) -> None:
    """Write each world's parameters into its own model copy and refresh derived constants."""
    feet = params.foot_geom_ids
    scratch = mujoco.MjData(base)
    nu = base.nu
    for w, m in enumerate(models):
        if cfg.on("foot_material"):
            m.geom_friction[feet, 0] = combined_friction(params.static_friction[w], cfg.ground_friction)
            m.geom_solref[feet, 0] = cfg.contact_timeconst_s
            m.geom_solref[feet, 1] = restitution_to_damping_ratio(params.restitution[w])
        ratio = params.link_mass_kg[w] / base.body_mass[1:]
        m.body_mass[1:] = params.link_mass_kg[w]
        m.body_inertia[1:] = base.body_inertia[1:] * ratio[:, None]  # uniform density change
        m.dof_armature[base.nv - nu:] = params.armature[w]
        mujoco.mj_setConst(m, scratch)  # masses and armature enter invweight, subtree mass, ...


@dataclass
class ResetDraw:
    """Reset-term draws for k resetting worlds (zeros / ones where a term is off)."""

    joint_pos_scale: np.ndarray
    """(k, nu) factor on the home joint angles (used by home resets only)."""
    base_lin_vel_w: np.ndarray
    """(k, 3) m/s, world frame."""
    base_ang_vel_w: np.ndarray
    """(k, 3) rad/s, world frame."""
    joint_vel: np.ndarray
    """(k, nu) rad/s."""
    base_torque_w: np.ndarray
    """(k, 3) N m, world frame, held on the pelvis for the episode."""


def sample_reset(cfg: RandomizationCfg, rngs: dict[str, np.random.Generator], k: int, nu: int,
                 home: bool) -> ResetDraw:
    """Draw the reset terms for ``k`` worlds; the joint scale is drawn for home resets only."""
    scale = np.ones((k, nu))
    if home and cfg.on("reset_joint_pos"):
        scale = _uniform(rngs["reset_joint_pos"], cfg.reset_joint_pos_scale, (k, nu))
    lin, ang = np.zeros((k, 3)), np.zeros((k, 3))
    if cfg.on("reset_base_velocity"):
        rng = rngs["reset_base_velocity"]
        lin = _uniform(rng, cfg.reset_base_lin_vel_m_per_s, (k, 3))
        ang = _uniform(rng, cfg.reset_base_ang_vel_rad_per_s, (k, 3))
    joint_vel = np.zeros((k, nu))
    if cfg.on("reset_joint_vel"):
        joint_vel = _uniform(rngs["reset_joint_vel"], cfg.reset_joint_vel_rad_per_s, (k, nu))
    torque = np.zeros((k, 3))
    if cfg.on("reset_base_torque"):
        torque = _uniform(rngs["reset_base_torque"], cfg.reset_base_torque_nm, (k, 3))
    return ResetDraw(scale, lin, ang, joint_vel, torque)


class PushScheduler:
    """Per-world countdown to the next push; draws intervals and velocity changes.

    The first interval of every world is drawn at construction; episode resets do not touch the
    countdown (see the module doc), only :meth:`reset` restarts it explicitly.
    """

    def __init__(self, cfg: RandomizationCfg, num_envs: int, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.enabled = cfg.on("push")
        self.time_left_s = np.full(num_envs, np.inf)
        self.reset(np.arange(num_envs))

    def reset(self, world_ids: np.ndarray) -> None:
        """Start a fresh interval for the given worlds (no-op when pushes are off)."""
        if self.enabled:
            self.time_left_s[world_ids] = _uniform(self.rng, self.cfg.push_interval_s, (len(world_ids),))

    def tick(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance time; return the worlds due for a push and their (k, 3) world velocity changes."""
        if not self.enabled:
            return np.zeros(0, dtype=np.int64), np.zeros((0, 3))
        self.time_left_s -= dt_s
        due = np.flatnonzero(self.time_left_s <= 1e-9)
        delta = np.zeros((len(due), 3))
        if len(due):
            delta[:, :2] = _uniform(self.rng, self.cfg.push_vel_m_per_s, (len(due), 2))
            self.time_left_s[due] += _uniform(self.rng, self.cfg.push_interval_s, (len(due),))
        return due, delta


__all__ = [
    "FOOT_GEOM_NAMES", "PushScheduler", "RandomizationCfg", "ResetDraw", "TERMS", "WorldParams",
    "apply_world_params", "combined_friction", "foot_geom_ids", "make_randomization_cfg",
    "restitution_to_damping_ratio", "sample_reset", "sample_world_params", "term_rngs",
]
