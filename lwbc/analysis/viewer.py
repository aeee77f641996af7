"""``lwbc view``: a web 3D viewer (viser) for recorded rollouts and for live text-driven play.

``lwbc view FILE.mcap`` serves a page on ``http://127.0.0.1:PORT`` showing the robot (the
model's geoms, posed by forward kinematics from the logged ``qpos``), the reference as a
translucent green ghost (the reference robot when the file has its state, else spheres at the
reference keypoints), a ground grid, a timeline slider with play / pause and a speed choice,
the active command and per-step metrics (base height, pelvis speed, mean keypoint distance to
the reference, fallen flag). ``lwbc view --policy CKPT --text "..."`` runs a student live in
one simulated world at real time; a text box changes the command (the ghost then plays the
command's reference clip from where the robot is, :mod:`lwbc.eval.ghost`).

viser ships its web client inside the wheel, so nothing is downloaded at run time. The port is
checked before the server starts: a taken port is one error naming it.
"""

from __future__ import annotations

import errno
import socket
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from lwbc.errors import LwbcError
from lwbc.eval.foxglove import GHOST_RGBA, display_geoms

SPEEDS: tuple[str, ...] = ("0.25", "0.5", "1", "2", "4")
ROBOT_RGB = (230, 90, 20)
"""The robot's colour in the viewer (orange, so a screenshot test can find it)."""


def check_port_free(host: str, port: int) -> None:
    """Raise one clear error when ``host:port`` cannot be bound (taken, or not a valid port)."""
    if not 1 <= port <= 65535:
        raise LwbcError(f"--port must be in 1..65535, got {port}")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        try:
            probe.bind((host, port))
        except OSError as err:
            if err.errno == errno.EADDRINUSE:
                raise LwbcError(f"port {port} on {host} is already in use; stop what serves there or choose "
                                "another with --port") from None
            raise LwbcError(f"cannot serve on {host}:{port} ({err.strerror})") from None


class RobotNodes:
    """The model's geoms as viser scene nodes under ``/<root>/<body>``; :meth:`pose` moves them."""

    def __init__(self, server: Any, model: mujoco.MjModel, root: str, rgb: tuple[int, int, int],
                 opacity: float | None = None) -> None:
        self.model, self.data = model, mujoco.MjData(model)
        geoms = display_geoms(model)
        self.bodies = sorted({int(b) for b in model.geom_bodyid[geoms]})
        self.frames = {b: server.scene.add_frame(f"/{root}/{model.body(b).name}", show_axes=False) for b in self.bodies}
        for g in geoms:
            self._add_geom(server, int(g), f"/{root}/{model.body(int(model.geom_bodyid[g])).name}/g{g}", rgb, opacity)

    def _add_geom(self, server: Any, g: int, name: str, rgb: tuple[int, int, int], opacity: float | None) -> None:
        m = self.model
        kind, size = int(m.geom_type[g]), m.geom_size[g]
        pose = {"position": tuple(m.geom_pos[g]), "wxyz": tuple(m.geom_quat[g])}
        style = {"color": rgb, "opacity": opacity}
        if kind == int(mujoco.mjtGeom.mjGEOM_BOX):
            server.scene.add_box(name, dimensions=tuple(2 * size), **style, **pose)
        elif kind == int(mujoco.mjtGeom.mjGEOM_SPHERE):
            server.scene.add_icosphere(name, radius=float(size[0]), **style, **pose)
        elif kind == int(mujoco.mjtGeom.mjGEOM_ELLIPSOID):
            server.scene.add_icosphere(name, radius=1.0, scale=tuple(size), **style, **pose)
        elif kind in (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER)):
            server.scene.add_cylinder(name, radius=float(size[0]), height=float(2 * size[1]), **style, **pose)
            if kind == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
                rot = np.zeros(9)
                mujoco.mju_quat2Mat(rot, m.geom_quat[g])
                axis = rot.reshape(3, 3)[:, 2]
                for k, sign in enumerate((-1.0, 1.0)):
                    server.scene.add_icosphere(f"{name}_cap{k}", radius=float(size[0]), **style,
                                               position=tuple(m.geom_pos[g] + sign * size[1] * axis))

    def pose(self, qpos: np.ndarray) -> None:
        """Place every body at its forward-kinematics pose for ``qpos``."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        for b, frame in self.frames.items():
            frame.position = tuple(self.data.xpos[b])
            frame.wxyz = tuple(self.data.xquat[b])


class KeypointNodes:
    """Spheres at the reference keypoints (when no reference robot state is known)."""

    def __init__(self, server: Any, count: int) -> None:
        rgb = tuple(int(255 * c) for c in GHOST_RGBA[:3])
        self.nodes = [server.scene.add_icosphere(f"/reference_keypoints/k{i}", radius=0.035, color=rgb, opacity=0.7)
                      for i in range(count)]

    def place(self, points_w: np.ndarray) -> None:
        """Move the spheres to (K, 3) world points."""
        for node, p in zip(self.nodes, points_w):
            node.position = tuple(p)


def _server(host: str, port: int, title: str) -> Any:
    import viser

    check_port_free(host, port)
    server = viser.ViserServer(host=host, port=port, label=title, verbose=False)
    server.scene.set_up_direction("+z")
    server.scene.add_grid("/ground", width=12.0, height=12.0, plane="xy", cell_size=0.5)
    server.scene.configure_environment_map(hdri=None)  # plain background and default lights: nothing to load
    server.scene.add_light_ambient("/ambient", intensity=1.2)  # without an environment map the default is dim
    return server


def _aim(server: Any, target: np.ndarray) -> None:
    """Start every client's camera looking at ``target`` from the front right (no camera animation)."""
    server.initial_camera.position = tuple(float(v) for v in np.asarray(target) + np.array([1.6, -1.6, 0.5]))
    server.initial_camera.look_at = tuple(float(v) for v in target)
    server.initial_camera.up = (0.0, 0.0, 1.0)


def _metrics_md(values: dict[str, str]) -> str:
    return "\n".join(f"- **{k}**: {v}" for k, v in values.items())


def view_rollout(path: str, host: str = "127.0.0.1", port: int = 8080, serve_s: float | None = None,
                 start_s: float = 0.0) -> dict[str, Any]:
    """Serve the viewer for a recorded rollout until interrupted (or for ``serve_s`` seconds), the timeline at
    ``start_s``."""
    from lwbc.analysis.replay import build_replay_model, robot_keypoints
    from lwbc.eval.recording import read_rollout

    rollout = read_rollout(path)
    model = build_replay_model(rollout)
    steps, dt = len(rollout.time_s), rollout.dt_s
    base_xy_speed = np.r_[0.0, np.linalg.norm(np.diff(rollout.qpos[:, :2], axis=0), axis=1) / dt]
    keypoint_err = None
    if rollout.reference_keypoint_pos_w is not None:
        own = robot_keypoints(model, rollout.qpos)
        keypoint_err = np.linalg.norm(own - rollout.reference_keypoint_pos_w, axis=-1).mean(axis=1)
    server = _server(host, port, f"lwbc view {Path(path).name}")
    robot = RobotNodes(server, model, "robot", ROBOT_RGB)
    ghost = (RobotNodes(server, model, "reference", tuple(int(255 * c) for c in GHOST_RGBA[:3]), GHOST_RGBA[3])
             if rollout.reference_qpos is not None else None)
    markers = KeypointNodes(server, rollout.reference_keypoint_pos_w.shape[1]) \
        if ghost is None and rollout.reference_keypoint_pos_w is not None else None
    head = rollout.records["lwbc"]
    server.gui.add_markdown(f"**{Path(path).name}**  \n{head.get('policy_kind', '')} policy, suite "
                            f"{head.get('suite', '')}, {steps} steps ({steps * dt:.2f} s)")
    end_s = max((steps - 1) * dt, dt)
    if not 0.0 <= start_s <= end_s:
        raise LwbcError(f"--time must be in [0, {end_s:.2f}] s (the rollout's length), got {start_s}")
    slider = server.gui.add_slider("time (s)", min=0.0, max=end_s, step=dt, initial_value=start_s)
    play = server.gui.add_button("play / pause")
    speed = server.gui.add_dropdown("speed", options=SPEEDS, initial_value="1")
    command_md = server.gui.add_markdown("")
    metrics_md = server.gui.add_markdown("")
    state = {"playing": False}

    def show(k: int) -> None:
        robot.pose(rollout.qpos[k])
        if ghost is not None:
            ghost.pose(rollout.reference_qpos[k])
        if markers is not None:
            markers.place(rollout.reference_keypoint_pos_w[k])
        ci = int(rollout.command_index[k])
        cmd = rollout.commands[ci] if ci < len(rollout.commands) else {"text": ""}
        command_md.content = f"**command {ci + 1}**: {cmd.get('text') or '(none)'}"
        values = {"t": f"{rollout.time_s[k]:.2f} s", "base height": f"{rollout.qpos[k, 2]:.3f} m",
                  "pelvis speed": f"{base_xy_speed[k]:.2f} m/s", "fallen": str(bool(rollout.fallen[k]))}
        if keypoint_err is not None:
            values["keypoint error"] = f"{1000 * keypoint_err[k]:.0f} mm"
        metrics_md.content = _metrics_md(values)

    slider.on_update(lambda _: show(min(steps - 1, int(round(slider.value / dt)))))
    play.on_click(lambda _: state.update(playing=not state["playing"]))
    first = min(steps - 1, int(round(start_s / dt)))
    _aim(server, rollout.qpos[first, :3] - np.array([0.0, 0.0, 0.2]))
    show(first)
    started, last = time.monotonic(), time.monotonic()
    try:
        while serve_s is None or time.monotonic() - started < serve_s:
            time.sleep(0.03)
            now = time.monotonic()
            if state["playing"]:
                t = slider.value + float(speed.value) * (now - last)
                slider.value = t if t <= slider.max else 0.0
            last = now
    finally:
        server.stop()
    return {"file": str(path), "url": f"http://{host}:{port}", "steps": steps}


def view_live(policy: str, text: str, host: str = "127.0.0.1", port: int = 8080, serve_s: float | None = None,
              reference_clips: list | None = None) -> dict[str, Any]:
    """Run a student live at real time, its command set from the page's text box; the ghost plays each
    command's reference clip from ``reference_clips`` (default: the built-in library). The evaluation
    stage simulates it (:class:`lwbc.eval.live.LiveStudent`); this page only draws it."""
    from lwbc.eval.live import LiveStudent

    live = LiveStudent(policy, text, reference_clips)
    server = _server(host, port, f"lwbc view --policy {live.path.name}")
    robot = RobotNodes(server, live.model, "robot", ROBOT_RGB)
    ghost_nodes = RobotNodes(server, live.model, "reference", tuple(int(255 * c) for c in GHOST_RGBA[:3]),
                             GHOST_RGBA[3])
    server.gui.add_markdown(f"**live**: {live.meta['kind']} {live.path.name} ({live.encoder.id})")
    box = server.gui.add_text("command", initial_value=text)
    play = server.gui.add_button("play / pause")
    speed = server.gui.add_dropdown("speed", options=SPEEDS, initial_value="1")
    reset = server.gui.add_button("reset robot")
    metrics_md = server.gui.add_markdown("")
    state: dict[str, Any] = {"playing": True}
    box.on_update(lambda _: live.set_command(box.value) if box.value.strip() else None)
    play.on_click(lambda _: state.update(playing=not state["playing"]))
    reset.on_click(lambda _: live.reset())
    _aim(server, live.robot_qpos()[:3] - np.array([0.0, 0.0, 0.2]))
    started = last = time.monotonic()
    budget = 0.0
    try:
        while serve_s is None or time.monotonic() - started < serve_s:
            time.sleep(0.005)
            now, elapsed = time.monotonic(), time.monotonic() - last
            last = now
            if not state["playing"]:
                continue
            # control steps owed to real time (at most 5 behind: a slow machine plays slower, it does not jump)
            budget = min(budget + elapsed * float(speed.value) / live.dt_s, 5.0)
            while budget >= 1.0:
                budget -= 1.0
                live.step()
            robot.pose(live.robot_qpos())
            shown = live.ghost_qpos()
            if shown is not None:
                ghost_nodes.pose(shown)
            metrics_md.content = _metrics_md(live.status())
    finally:
        server.stop()
        live.close()
    return {"policy": str(live.path), "url": f"http://{host}:{port}", "simulated_s": live.time_s}


__all__ = ["SPEEDS", "ROBOT_RGB", "check_port_free", "RobotNodes", "KeypointNodes", "view_rollout", "view_live"]
