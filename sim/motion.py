"""Time-optimal, jerk-limited joint-space motion with ruckig.

Every motion of the arm is one ruckig trajectory from the current joint state
(position, velocity, acceleration) to a target at rest, synchronised so that all
joints arrive together, within per-joint velocity, acceleration and jerk limits.
A straight line of the gripper is a :class:`PathTrajectory`: the joints follow a
spline through the line's IK waypoints, and one ruckig profile times the travel
along it. The arm (``sim.arm``) samples either at the simulation rate and tracks
it by position control.

Examples
--------
>>> limits = MotionLimits(velocity=(0.6, 0.6), acceleration=(1.0, 1.0), jerk=(5.0, 5.0))
>>> trajectory = plan_joint_motion([0.0, 0.0], [1.0, -0.5], limits)
>>> round(trajectory.duration, 3)
2.467
>>> q, qd, qdd = trajectory.at(trajectory.duration)
>>> [round(float(v), 6) for v in q]
[1.0, -0.5]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory
from scipy.interpolate import CubicSpline

from graspling.errors import InvalidInput, MotionError


@dataclass(frozen=True)
class MotionLimits:
    """Per-joint kinematic limits: rad/s, rad/s^2, rad/s^3."""

    velocity: tuple[float, ...]
    acceleration: tuple[float, ...]
    jerk: tuple[float, ...]

    def __post_init__(self) -> None:
        sizes = {len(self.velocity), len(self.acceleration), len(self.jerk)}
        if len(sizes) != 1:
            raise InvalidInput(f"MotionLimits: velocity, acceleration and jerk need one value "
                               f"per joint, got lengths {sorted(sizes)}")
        for name in ("velocity", "acceleration", "jerk"):
            values = getattr(self, name)
            if not all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in values):
                raise InvalidInput(f"MotionLimits.{name} must be positive and finite, got {values}")

    @property
    def dofs(self) -> int:
        return len(self.velocity)

    def scaled(self, factor: float) -> "MotionLimits":
        """Slower limits (``factor`` in (0, 1]) for careful motions such as the approach:
        velocity scales by ``factor``, acceleration by ``factor**2``, jerk by ``factor**3``
        (the same motion in time stretched by ``1/factor``)."""
        if not 0 < factor <= 1:
            raise InvalidInput(f"MotionLimits.scaled: factor must lie in (0, 1], got {factor}")
        return MotionLimits(tuple(v * factor for v in self.velocity),
                            tuple(a * factor ** 2 for a in self.acceleration),
                            tuple(j * factor ** 3 for j in self.jerk))


class JointTrajectory:
    """A planned ruckig trajectory: position, velocity and acceleration at any time."""

    def __init__(self, trajectory: Trajectory, start: np.ndarray, target: np.ndarray,
                 limits: MotionLimits) -> None:
        self._trajectory = trajectory
        self.start = start
        self.target = target
        self.limits = limits

    @property
    def duration(self) -> float:
        """Seconds from start to rest at the target."""
        return float(self._trajectory.duration)

    @property
    def dofs(self) -> int:
        return len(self.start)

    def at(self, time: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, qd, qdd)`` at ``time`` seconds (clamped to the trajectory's span)."""
        q, qd, qdd = self._states(np.array([time], dtype=float))
        return q[0], qd[0], qdd[0]

    def _states(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Q, QD, QDD)`` at ``times`` (clamped to the span), each ``(K, dofs)``."""
        states = [self._trajectory.at_time(min(max(float(t), 0.0), self.duration)) for t in times]
        return tuple(np.array([state[k] for state in states], dtype=float).reshape(len(times), -1)
                     for k in range(3))

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Times ``t_k = k dt`` up to and including the end, and ``(Q, QD, QDD)`` there,
        each ``(K, dofs)``."""
        if not dt > 0:
            raise InvalidInput(f"{type(self).__name__}.sample: dt must be positive, got {dt}")
        steps = max(1, int(math.ceil(self.duration / dt - 1e-9)))
        times = np.minimum(np.arange(1, steps + 1) * dt, self.duration)
        return (times, *self._states(times))

    def peak_velocity(self) -> np.ndarray:
        """The largest absolute velocity each joint reaches (from ruckig's profiles)."""
        _, _, qd, _ = self.sample(1e-3)
        return np.abs(qd).max(axis=0)


class PathTrajectory(JointTrajectory):
    """A joint path through waypoints, travelled once from rest to rest.

    The joints follow the cubic spline ``q(s)`` through the waypoints over the path
    parameter ``s`` (m, the gripper's distance along its line at the waypoints), and
    ``s(t)`` is one ruckig profile from 0 to the path's ``length``: the motion
    never turns back along the path, whatever the joints do between waypoints.
    ``speed`` is the profile's speed limit, at most the one asked for and lowered
    where a joint's limits demand it (near a wrist singularity); a short path may
    not reach it."""

    def __init__(self, spline: CubicSpline, profile: JointTrajectory, length: float,
                 speed: float, limits: MotionLimits) -> None:
        self._spline = spline
        self._profile = profile
        self.length = length
        self.speed = speed
        self.start = np.asarray(spline(0.0))
        self.target = np.asarray(spline(length))
        self.limits = limits

    @property
    def duration(self) -> float:
        return self._profile.duration

    def _states(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, sd, sdd = self._profile._states(times)
        s = np.clip(s[:, 0], 0.0, self.length)
        d1, d2 = self._spline(s, 1), self._spline(s, 2)
        return self._spline(s), d1 * sd, d2 * sd ** 2 + d1 * sdd


#: a joint whose rate along the path stays below this (rad/m) does not move
_STILL = 1e-9
#: caps of the path's acceleration (m/s^2) and jerk (m/s^3) where no joint bounds them
_PATH_ACCELERATION = 1e3
_PATH_JERK = 1e5


def plan_path_motion(waypoints, stations, limits: MotionLimits, speed: float) -> PathTrajectory:
    """Plan the travel through joint ``waypoints`` (``(K, dofs)``, the first where the
    arm starts) at the path ``stations`` (``(K,)``, increasing from 0, m) at up to
    ``speed`` m/s, from rest to rest.

    The path speed and acceleration are bounded so that every joint stays within
    its velocity and acceleration limits along the spline: ``|q'| v`` within the
    velocity limit, the curvature term ``|q''| v**2`` within half the acceleration
    limit and the rest of it for ``|q'| a``, with ``q' = dq/ds`` sampled eight
    times per waypoint interval. The path's jerk is the joint jerk limit over the
    largest ``|q'|``. That bounds the part of a joint's jerk from the path's own
    jerk; the curvature terms come on top of it, by up to about a third of the
    limit near a wrist singularity (measured on a mug's place descent in
    ``tests/sim/test_arm.py``; the limits' jerk is ours, not Kinova's, and only
    shapes the profile).

    Raises
    ------
    InvalidInput
        Fewer than two waypoints, stations not increasing from 0, waypoints that
        are all the same, non-finite values or a speed that is not positive.

    Examples
    --------
    >>> limits = MotionLimits(velocity=(0.6, 0.6), acceleration=(1.0, 1.0), jerk=(5.0, 5.0))
    >>> path = plan_path_motion([[0.0, 0.0], [0.1, 0.05], [0.3, 0.1]], [0.0, 0.02, 0.04],
    ...                         limits, speed=0.05)
    >>> # the first joint speeds up from 5 to 10 rad/m along the path: that bend limits the speed
    >>> round(path.speed, 3), [round(float(v), 6) for v in path.at(path.duration)[0]]
    (0.045, [0.3, 0.1])
    """
    q = np.asarray(waypoints, dtype=float)
    stations = np.asarray(stations, dtype=float).reshape(-1)
    if q.ndim != 2 or q.shape[1] != limits.dofs or q.shape[0] < 2 or q.shape[0] != stations.shape[0]:
        raise InvalidInput(f"plan_path_motion: needs at least two waypoints of {limits.dofs} joints "
                           f"and one station each, got waypoints {q.shape} and stations {stations.shape}")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(stations))):
        raise InvalidInput("plan_path_motion: waypoints and stations must be finite")
    if stations[0] != 0.0 or np.any(np.diff(stations) <= 0):
        raise InvalidInput("plan_path_motion: stations must start at 0 and increase, "
                           f"got {stations.tolist()}")
    if not (math.isfinite(speed) and speed > 0):
        raise InvalidInput(f"plan_path_motion: speed must be positive, got {speed}")
    spline = CubicSpline(stations, q, axis=0)
    length = float(stations[-1])
    grid = np.linspace(0.0, length, 8 * (len(stations) - 1) + 1)
    d1, d2 = np.abs(spline(grid, 1)), np.abs(spline(grid, 2))
    if not np.any(d1 > _STILL):
        raise InvalidInput("plan_path_motion: the waypoints are all the same; no joint moves")
    velocity, acceleration, jerk = (np.asarray(v, dtype=float) for v in
                                    (limits.velocity, limits.acceleration, limits.jerk))
    with np.errstate(divide="ignore", over="ignore"):
        v = min(speed, float(np.min(velocity / d1)), float(np.min(np.sqrt(0.5 * acceleration / d2))))
        a = float(np.min((acceleration - d2 * v ** 2) / d1))
        j = float(np.min(jerk / d1.max(axis=0)))
    # joints that hardly move put no bound of their own on the path
    a, j = min(a, _PATH_ACCELERATION), min(j, _PATH_JERK)
    profile = plan_joint_motion([0.0], [length], MotionLimits((v,), (a,), (j,)))
    return PathTrajectory(spline, profile, length, v, limits)


def _vector(name: str, values, dofs: int | None) -> np.ndarray:
    array = np.asarray(values, dtype=float).reshape(-1)
    if dofs is not None and array.shape != (dofs,):
        raise InvalidInput(f"plan_joint_motion: {name} needs {dofs} values, got {array.shape[0]}")
    if not np.all(np.isfinite(array)):
        raise InvalidInput(f"plan_joint_motion: {name} must be finite, got {array.tolist()}")
    return array


def plan_joint_motion(start, target, limits: MotionLimits, start_velocity=None,
                      start_acceleration=None, target_velocity=None) -> JointTrajectory:
    """Plan the time-optimal synchronised trajectory from ``start`` to ``target``
    (at rest there unless ``target_velocity`` is given, to pass through it moving).

    Parameters
    ----------
    start, target : array_like, shape (dofs,)
        Joint positions, rad.
    limits : MotionLimits
        The velocity, acceleration and jerk bounds of each joint.
    start_velocity, start_acceleration : array_like, optional
        The current joint velocity and acceleration (zero when omitted), so that a
        motion can start from a moving arm without a jump.
    target_velocity : array_like, optional
        The velocity to pass ``target`` with (zero when omitted); the acceleration
        there is always zero, so consecutive segments join smoothly.

    Raises
    ------
    InvalidInput
        Wrong lengths or non-finite values.
    MotionError
        ruckig finds no trajectory (for example a start state already beyond the limits).
    """
    dofs = limits.dofs
    q0 = _vector("start", start, dofs)
    q1 = _vector("target", target, dofs)
    v0 = np.zeros(dofs) if start_velocity is None else _vector("start_velocity", start_velocity, dofs)
    a0 = (np.zeros(dofs) if start_acceleration is None
          else _vector("start_acceleration", start_acceleration, dofs))
    inp = InputParameter(dofs)
    inp.current_position = q0.tolist()
    inp.current_velocity = v0.tolist()
    inp.current_acceleration = a0.tolist()
    inp.target_position = q1.tolist()
    inp.target_velocity = ([0.0] * dofs if target_velocity is None
                           else _vector("target_velocity", target_velocity, dofs).tolist())
    inp.target_acceleration = [0.0] * dofs
    inp.max_velocity = list(limits.velocity)
    inp.max_acceleration = list(limits.acceleration)
    inp.max_jerk = list(limits.jerk)
    # Phase synchronisation: all joints start and arrive together along proportional
    # profiles (a straight line in joint space); ruckig falls back to time
    # synchronisation where the start or target state does not allow it.
    inp.synchronization = Synchronization.Phase
    trajectory = Trajectory(dofs)
    result = Ruckig(dofs).calculate(inp, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise MotionError(f"ruckig found no trajectory from {np.round(q0, 4).tolist()} to "
                          f"{np.round(q1, 4).tolist()}: {result}")
    return JointTrajectory(trajectory, q0, q1, limits)
