"""The simulated base: a unicycle with speed, turn-rate and acceleration limits, a trajectory
tracking controller, and collision checks against static and moving geometry.

Limits (paper, Implementation Details): ``|v| <= 1 m/s``, ``|omega| <= 1 rad/s``,
``|dv/dt| <= 1 m/s^2``. The tracker is Kanayama's controller on a time-parameterised reference
``p_ref(t)`` (``Command.trajectory_xy_m`` sampled every ``dt_s`` from ``t0_s``):
``v = v_r cos(e_yaw) + k_x e_x``, ``omega = omega_r + v_r (k_y e_y + k_yaw sin(e_yaw))``, with the
error ``(e_x, e_y)`` in the robot frame. A reference *behind* the robot (``e_x < 0``: the robot is
ahead of schedule, e.g. a new trajectory that starts where the robot was when it was planned) is
re-synchronised: the tracker follows the trajectory's point nearest to the robot within the next
``RESYNC_S`` plus ``LOOKAHEAD_S``, as a path follower does, instead of turning back to the stale
point. A reference still more than ``REACQUIRE_M`` away and over 60 deg off the heading is
first turned toward in place. Without a trajectory
``(v_mps, omega_radps)`` are used directly; ``stop`` brakes at the acceleration limit.

Collisions: the robot is a disc of ``radius_m``; a step that would overlap a static obstacle
(an interval in the robot's height band; conservative at the grid resolution) or a moving agent
is not taken, the robot stops (it may still turn in place), and one collision is counted per
contact episode, which ends once the robot is ``CONTACT_RELEASE_M`` clear again. A contact is
*static* when the blocked step overlaps static geometry (``Robot.last_static_collisions`` counts
them per ``advance``), else it is with a moving agent. The robot never enters an obstacle.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from get_jax.config import config_dict
from get_jax.pytree import spec_dataclass
from get_jax.types import Command


@spec_dataclass
class RobotSpec:
    """Base model (``configs/sensor/robot.yaml``)."""

    radius_m: float = 0.35  # footprint disc
    height_m: float = 1.2  # obstacles below this height block the robot
    max_speed_mps: float = 1.0
    max_reverse_mps: float = 0.3
    max_omega_radps: float = 1.0
    max_accel_mps2: float = 1.0
    max_alpha_radps2: float = 3.0  # turn-rate change limit
    control_dt_s: float = 0.05  # integration / control tick
    k_x: float = 1.0  # tracker gains (Kanayama)
    k_y: float = 2.0
    k_yaw: float = 2.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not v > 0:
                raise ValueError(f"RobotSpec.{f.name} must be positive, got {v!r}")

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> RobotSpec:
        cfg = config_dict(cls, cfg, "robot config")
        return cls(**dict(cfg))


@dataclasses.dataclass
class RobotState:
    x_m: float
    y_m: float
    yaw_rad: float
    v_mps: float = 0.0
    omega_radps: float = 0.0
    in_contact: bool = False  # touching something in the last tick

    def pose(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.yaw_rad])


REACQUIRE_M = 0.3  # reference farther than this and behind the robot: turn toward it first
RESYNC_S = 5.0  # a reference behind the robot is searched this far ahead for the nearest point
LOOKAHEAD_S = 0.3  # ... and followed this much beyond it


def _wrap(a: float) -> float:
    return (a + np.pi) % (2 * np.pi) - np.pi


def reference(cmd: Command, t: float) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """Reference position (2,), velocity (2,), turn rate and whether ``t`` is past the end."""
    traj = np.asarray(cmd.trajectory_xy_m, np.float64)
    k = traj.shape[0]
    if k == 1:
        return traj[0], np.zeros(2), 0.0, True
    s = (t - cmd.t0_s) / cmd.dt_s
    end = s >= k - 1
    s = float(np.clip(s, 0.0, k - 1 - 1e-9))
    i = int(s)
    f = s - i
    p = traj[i] * (1 - f) + traj[i + 1] * f
    vel = (traj[i + 1] - traj[i]) / cmd.dt_s
    j = min(i + 1, k - 2)
    vel2 = (traj[j + 1] - traj[j]) / cmd.dt_s
    h1, h2 = np.arctan2(vel[1], vel[0]), np.arctan2(vel2[1], vel2[0])
    omega = _wrap(h2 - h1) / cmd.dt_s if np.hypot(*vel2) > 1e-6 and np.hypot(*vel) > 1e-6 else 0.0
    if end:
        vel = np.zeros(2)
        omega = 0.0
    return p, vel, omega, end


def _resync_time(cmd: Command, t: float, xy: np.ndarray) -> float:
    """The time of the trajectory point nearest to ``xy`` among those from ``t`` to
    ``t + RESYNC_S``, plus ``LOOKAHEAD_S`` (``t`` itself when the scheduled point is nearest)."""
    traj = np.asarray(cmd.trajectory_xy_m, np.float64)
    i0 = int(np.clip(np.floor((t - cmd.t0_s) / cmd.dt_s), 0, len(traj) - 1))
    i1 = min(len(traj), i0 + 1 + int(np.ceil(RESYNC_S / cmd.dt_s)))
    d = np.hypot(*(traj[i0:i1] - xy).T)
    k = int(np.argmin(d))
    if k == 0:
        return t
    return cmd.t0_s + (i0 + k) * cmd.dt_s + LOOKAHEAD_S


def control(
    spec: RobotSpec, state: RobotState, cmd: Command | None, t: float
) -> tuple[float, float]:
    """Desired ``(v, omega)`` before limits."""
    if cmd is None or cmd.stop:
        return 0.0, 0.0
    if cmd.trajectory_xy_m is None or len(cmd.trajectory_xy_m) == 0:
        return float(cmd.v_mps), float(cmd.omega_radps)
    p_ref, v_ref_xy, omega_ref, end = reference(cmd, t)
    dx, dy = p_ref[0] - state.x_m, p_ref[1] - state.y_m
    c, s = np.cos(state.yaw_rad), np.sin(state.yaw_rad)
    if c * dx + s * dy < 0 and not end:
        t_sync = _resync_time(cmd, t, np.array([state.x_m, state.y_m]))
        if t_sync > t:
            p_ref, v_ref_xy, omega_ref, end = reference(cmd, t_sync)
            dx, dy = p_ref[0] - state.x_m, p_ref[1] - state.y_m
    ex, ey = c * dx + s * dy, -s * dx + c * dy
    v_r = float(np.hypot(*v_ref_xy))
    if v_r < 1e-6:
        dist = float(np.hypot(dx, dy))
        if dist < 0.1:
            return 0.0, 0.0
        heading_err = _wrap(np.arctan2(dy, dx) - state.yaw_rad)
        v = spec.k_x * ex if abs(heading_err) < np.pi / 3 else 0.0
        v = min(v, float(np.sqrt(2.0 * spec.max_accel_mps2 * dist)))
        return v, spec.k_yaw * heading_err
    dist = float(np.hypot(dx, dy))
    bearing_err = _wrap(np.arctan2(dy, dx) - state.yaw_rad)
    if dist > REACQUIRE_M and abs(bearing_err) > np.pi / 3:
        # far off and facing away (after a collision, or a reference that jumped): turn in
        # place toward the reference first, as Kanayama's law would back into obstacles
        return 0.0, spec.k_yaw * bearing_err
    yaw_r = np.arctan2(v_ref_xy[1], v_ref_xy[0])
    eyaw = _wrap(yaw_r - state.yaw_rad)
    v = v_r * np.cos(eyaw) + spec.k_x * ex
    omega = omega_ref + v_r * (spec.k_y * ey + spec.k_yaw * np.sin(eyaw))
    # brake in time for the end of the reference (no overshoot at the acceleration limit)
    end_xy = np.asarray(cmd.trajectory_xy_m[-1], np.float64)
    d_end = float(np.hypot(end_xy[0] - state.x_m, end_xy[1] - state.y_m))
    v = min(v, float(np.sqrt(2.0 * spec.max_accel_mps2 * d_end)))
    return float(v), float(omega)


def limit(spec: RobotSpec, state: RobotState, v: float, omega: float, dt: float):
    """Apply speed, turn-rate and acceleration limits."""
    v = float(np.clip(v, -spec.max_reverse_mps, spec.max_speed_mps))
    omega = float(np.clip(omega, -spec.max_omega_radps, spec.max_omega_radps))
    dv = spec.max_accel_mps2 * dt
    dw = spec.max_alpha_radps2 * dt
    v = float(np.clip(v, state.v_mps - dv, state.v_mps + dv))
    omega = float(np.clip(omega, state.omega_radps - dw, state.omega_radps + dw))
    return v, omega


CONTACT_RELEASE_M = 0.1  # a contact ends once the robot is this much farther than its radius


class Robot:
    """Integrates the base through a scene, checking collisions every control tick."""

    def __init__(self, spec: RobotSpec, scene):
        self.spec = spec
        self.scene = scene
        self.clearance_m = scene.clearance_map(spec.height_m)
        self.last_static_collisions = 0  # static contacts of the last advance() call

    def static_clearance(self, xy: np.ndarray) -> float:
        """A lower bound of the distance from ``xy`` to static obstacles (the cell centre's
        clearance minus the offset from the centre: distances are 1-Lipschitz)."""
        w = self.scene.world
        c = w.world_to_cell(xy)
        nx, ny = w.shape
        if not (0 <= c[0] < nx and 0 <= c[1] < ny):
            return 0.0
        centre = w.origin_xy_m + (c + 0.5) * w.resolution_m
        return float(self.clearance_m[c[0], c[1]]) - float(np.hypot(*(xy - centre)))

    def dynamic_clearance(self, xy: np.ndarray, t: float) -> float:
        ag = self.scene.agents
        return float(np.min(ag.distance_to(t, xy))) if ag.n else np.inf

    def agents_may_reach(self, state: RobotState, t0: float, duration_s: float) -> bool:
        """Whether any moving agent can come within ``radius_m + CONTACT_RELEASE_M`` of the
        robot between ``t0`` and ``t0 + duration_s``. A lower bound of each agent's footprint
        distance over the interval: the centres' distance at ``t0``, less the agent's
        circumscribed radius (its yaw jumps at loop corners), less how far both can move (the
        agent's arc length, the robot's speed limit; one tick and a metre of margin). When it is
        False the dynamic clearance can change no comparison in :meth:`advance` and is skipped.
        """
        ag = self.scene.agents
        if not ag.n:
            return False
        sp = self.spec
        centre = ag.poses(t0)[:, :2]
        robot_speed = max(sp.max_speed_mps, sp.max_reverse_mps, abs(state.v_mps))
        reach = (robot_speed + ag.speed_mps) * (duration_s + sp.control_dt_s) + 1.0
        lower = (np.hypot(*(centre - [state.x_m, state.y_m]).T)
                 - np.hypot(ag.half_size_m[:, 0], ag.half_size_m[:, 1]) - reach)  # fmt: skip
        return bool(np.any(lower <= sp.radius_m + CONTACT_RELEASE_M))

    def advance(
        self, state: RobotState, cmd: Command | None, t0: float, duration_s: float
    ) -> tuple[RobotState, float, int, list[np.ndarray]]:
        """Run ``cmd`` for ``duration_s`` from time ``t0``.

        Returns the new state, the path length driven, the new collisions, and the poses at each
        tick (for the explored-area bookkeeping and the picture).
        """
        sp = self.spec
        n = max(1, int(round(duration_s / sp.control_dt_s)))
        dt = duration_s / n
        length = 0.0
        collisions = 0
        self.last_static_collisions = 0  # of this call's collisions, contacts with static geometry
        trace = []
        st = dataclasses.replace(state)
        agents_near = self.agents_may_reach(state, t0, duration_s)
        for k in range(n):
            t = t0 + k * dt
            v, w = control(sp, st, cmd, t)
            v, w = limit(sp, st, v, w, dt)
            yaw_mid = st.yaw_rad + 0.5 * w * dt
            nxt = np.array([st.x_m + v * dt * np.cos(yaw_mid), st.y_m + v * dt * np.sin(yaw_mid)])
            clear = self.static_clearance(nxt)
            if agents_near:
                clear = min(clear, self.dynamic_clearance(nxt, t + dt))
            if clear >= sp.radius_m:
                length += abs(v) * dt
                st.x_m, st.y_m = float(nxt[0]), float(nxt[1])
                st.yaw_rad = _wrap(st.yaw_rad + w * dt)
                st.v_mps, st.omega_radps = v, w
                if clear >= sp.radius_m + CONTACT_RELEASE_M:
                    st.in_contact = False
            else:
                if not st.in_contact:
                    collisions += 1
                    if self.static_clearance(nxt) < sp.radius_m:
                        self.last_static_collisions += 1
                st.in_contact = True
                st.yaw_rad = _wrap(st.yaw_rad + w * dt)  # turning in place is always safe
                st.v_mps, st.omega_radps = 0.0, w
            trace.append(st.pose())
        return st, length, collisions, trace
