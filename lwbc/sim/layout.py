"""Observation and action layouts shared by the simulator, the teacher task and the students.

Every vector is a concatenation of named blocks; ``offsets(layout)`` gives each block's slice.
Joint quantities are in the canonical actuated-joint order (``lwbc.robot.joints``); joint
positions are relative to the home pose. Frames: ``_b`` is the pelvis (base) frame.
"""

from __future__ import annotations

NUM_ACTIONS = 27
NUM_KEYPOINTS = 7
NUM_LINKS = 28
NUM_FUTURE_FRAMES = 6
NUM_DOF_COMMANDS = 15

Layout = tuple[tuple[str, int], ...]

PROPRIO_LAYOUT: Layout = (
    ("joint_pos", NUM_ACTIONS),        # rad, relative to the home pose
    ("joint_vel", NUM_ACTIONS),        # rad/s
    ("base_lin_vel_b", 3),             # m/s
    ("base_ang_vel_b", 3),             # rad/s
    ("projected_gravity_b", 3),        # unit vector
    ("last_action", NUM_ACTIONS),      # rad, the absolute PD targets applied last step, minus home
)
"""The student's proprioceptive observation o_t (90 dims)."""

PRIVILEGED_LAYOUT: Layout = (
    ("static_friction", 1),
    ("dynamic_friction", 1),
    ("restitution", 1),
    ("joint_armature", NUM_ACTIONS),   # kg m^2
    ("link_mass", NUM_LINKS),          # kg: pelvis then one link per actuated joint
    ("external_force_b", 3),           # N, the push / disturbance force on the pelvis
    ("external_torque_b", 3),          # N m
)
"""Simulation-only facts in the teacher state (64 dims)."""

TEACHER_STATE_LAYOUT: Layout = (
    ("base_lin_vel_b", 3),
    ("base_ang_vel_b", 3),
    ("projected_gravity_b", 3),
    ("keypoint_pos_b", 3 * NUM_KEYPOINTS),
    ("joint_pos", NUM_ACTIONS),
    ("joint_vel", NUM_ACTIONS),
    ("last_action", NUM_ACTIONS),
    ("privileged", sum(n for _, n in PRIVILEGED_LAYOUT)),
)
"""The teacher's robot state s_t (175 dims)."""

REFERENCE_LAYOUT: Layout = (
    ("future_keypoint_pos_b", NUM_FUTURE_FRAMES * NUM_KEYPOINTS * 3),  # frames t+1..t+6, in the robot's base frame
    ("dof_commands", NUM_DOF_COMMANDS),  # reference waist yaw + 14 arm joints, relative to home
)
"""The teacher's reference s_ref (141 dims)."""

TRACKER_REFERENCE_LAYOUT: Layout = REFERENCE_LAYOUT + (
    ("ref_joint_pos", NUM_ACTIONS),    # reference angles of all 27 joints at t + dt, relative to home
    ("ref_joint_vel", NUM_ACTIONS),    # rad/s, same instant
    ("anchor_pos_b", 3),               # reference pelvis position in the robot's base frame (m)
    ("anchor_rot6d_b", 6),             # reference pelvis orientation in the base frame: first two columns
)
"""The ``tracker`` observation's reference (204 dims): the paper's s_ref plus the full joint
reference that the residual actions add to, and the anchor's reference pose relative to the robot."""

TEACHER_REFERENCE_LAYOUTS: dict[str, Layout] = {"paper": REFERENCE_LAYOUT, "tracker": TRACKER_REFERENCE_LAYOUT}
"""Reference layout of each teacher observation set (``TaskCfg.observation``)."""

STUDENT_HISTORY_STEPS = 20
STUDENT_HISTORY_RATE_HZ = 10.0


def size(layout: Layout) -> int:
    """Total number of dims of a layout."""
    return sum(n for _, n in layout)


def offsets(layout: Layout) -> dict[str, slice]:
    """Slice of each named block."""
    out: dict[str, slice] = {}
    start = 0
    for name, n in layout:
        out[name] = slice(start, start + n)
        start += n
    return out


assert size(PROPRIO_LAYOUT) == 90
assert size(PRIVILEGED_LAYOUT) == 64
assert size(TEACHER_STATE_LAYOUT) == 175
assert size(REFERENCE_LAYOUT) == 141
assert size(TRACKER_REFERENCE_LAYOUT) == 204
