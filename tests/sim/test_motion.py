"""ruckig joint trajectories: limits, synchronisation, continuity, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from graspling.errors import InvalidInput
from graspling.sim.motion import MotionLimits, PathTrajectory, plan_joint_motion, plan_path_motion

LIMITS = MotionLimits(velocity=(0.63, 0.63, 0.63, 0.84, 0.84, 0.84),
                      acceleration=(1.0, 1.0, 1.0, 1.3, 1.3, 1.3),
                      jerk=(5.0, 5.0, 5.0, 6.5, 6.5, 6.5))


def _derivatives(trajectory, dt=1e-3):
    times, q, qd, qdd = trajectory.sample(dt)
    return times, q, qd, qdd


def test_trajectory_ends_at_rest_on_the_target():
    start = np.zeros(6)
    target = np.array([1.0, -0.5, 0.3, 2.0, -1.0, 0.1])
    trajectory = plan_joint_motion(start, target, LIMITS)
    q, qd, qdd = trajectory.at(trajectory.duration)
    np.testing.assert_allclose(q, target, atol=1e-9)
    np.testing.assert_allclose(qd, 0.0, atol=1e-9)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-9)
    np.testing.assert_allclose(trajectory.at(0.0)[0], start, atol=1e-12)


def test_velocity_acceleration_and_jerk_stay_within_the_limits():
    trajectory = plan_joint_motion(np.zeros(6), [2.0, -1.5, 1.0, 3.0, -2.5, 0.5], LIMITS)
    dt = 1e-3
    _, q, qd, qdd = _derivatives(trajectory, dt)
    assert np.all(np.abs(qd) <= np.array(LIMITS.velocity) + 1e-9)
    assert np.all(np.abs(qdd) <= np.array(LIMITS.acceleration) + 1e-9)
    jerk = np.diff(qdd, axis=0) / dt
    assert np.all(np.abs(jerk) <= np.array(LIMITS.jerk) * 1.01 + 1e-6)
    # the numerical derivative of the position agrees with ruckig's velocity
    np.testing.assert_allclose(np.diff(q, axis=0) / dt, (qd[1:] + qd[:-1]) / 2, atol=2e-3)


def test_the_longest_joint_reaches_its_velocity_limit_and_all_joints_finish_together():
    target = np.array([3.0, 0.2, 0.0, 0.1, -0.1, 0.0])
    trajectory = plan_joint_motion(np.zeros(6), target, LIMITS)
    peak = trajectory.peak_velocity()
    assert peak[0] == pytest.approx(LIMITS.velocity[0], rel=1e-3)      # time-optimal
    # synchronised: the short joints move slower and are still moving near the end
    assert peak[1] < 0.2 * LIMITS.velocity[1]
    _, qd_late, _ = trajectory.at(0.8 * trajectory.duration)
    assert abs(qd_late[1]) > 0
    # a single joint alone gives a duration no longer than the synchronised one
    alone = plan_joint_motion(np.zeros(6), [3.0, 0, 0, 0, 0, 0], LIMITS)
    assert alone.duration == pytest.approx(trajectory.duration, rel=1e-6)


def test_start_velocity_is_continued_without_a_jump():
    v0 = np.array([0.3, 0, 0, 0, 0, 0])
    trajectory = plan_joint_motion(np.zeros(6), [1.0, 0, 0, 0, 0, 0], LIMITS, start_velocity=v0)
    _, qd, _ = trajectory.at(0.0)
    np.testing.assert_allclose(qd, v0, atol=1e-9)


def test_scaled_limits_stretch_time():
    target = [1.0, 0.5, 0.0, 0.0, 0.0, 0.0]
    fast = plan_joint_motion(np.zeros(6), target, LIMITS)
    slow = plan_joint_motion(np.zeros(6), target, LIMITS.scaled(0.5))
    assert slow.duration == pytest.approx(2 * fast.duration, rel=1e-6)


@pytest.mark.parametrize("kwargs", [
    dict(velocity=(1.0, 1.0), acceleration=(1.0,), jerk=(1.0, 1.0)),
    dict(velocity=(1.0,), acceleration=(0.0,), jerk=(1.0,)),
    dict(velocity=(float("nan"),), acceleration=(1.0,), jerk=(1.0,)),
])
def test_bad_limits_are_rejected(kwargs):
    with pytest.raises(InvalidInput):
        MotionLimits(**kwargs)


def test_bad_targets_are_rejected():
    with pytest.raises(InvalidInput, match="target needs 6"):
        plan_joint_motion(np.zeros(6), [0.0, 1.0], LIMITS)
    with pytest.raises(InvalidInput, match="finite"):
        plan_joint_motion(np.zeros(6), [0.0, 1.0, np.inf, 0, 0, 0], LIMITS)
    with pytest.raises(InvalidInput):
        LIMITS.scaled(1.5)


joint = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=40, deadline=None)
@given(st.lists(joint, min_size=6, max_size=6), st.lists(joint, min_size=6, max_size=6))
def test_any_motion_respects_the_limits_and_arrives(start, target):
    trajectory = plan_joint_motion(start, target, LIMITS)
    _, q, qd, qdd = trajectory.sample(5e-3)
    assert np.all(np.abs(qd) <= np.array(LIMITS.velocity) + 1e-9)
    assert np.all(np.abs(qdd) <= np.array(LIMITS.acceleration) + 1e-9)
    np.testing.assert_allclose(q[-1], target, atol=1e-8)


def _wrist_path(n=8, length=0.16):
    """Waypoints like a straight line passing a wrist singularity: one joint's rate
    along the path grows tenfold, another's changes sign."""
    stations = np.linspace(0.0, length, n + 1)
    u = stations / length
    q = np.zeros((n + 1, 6))
    q[:, 1] = 0.4 * u
    q[:, 3] = 0.35 * u ** 3 + 0.1 * u
    q[:, 4] = -0.4 * u + 0.3 * u ** 2
    return stations, q


def test_a_path_passes_its_waypoints_from_rest_to_rest_and_never_turns_back():
    stations, q = _wrist_path()
    path = plan_path_motion(q, stations, LIMITS, speed=0.08)
    assert isinstance(path, PathTrajectory)
    times, samples, qd, _ = path.sample(1e-3)
    np.testing.assert_allclose(path.at(0.0)[0], q[0], atol=1e-12)
    np.testing.assert_allclose(samples[-1], q[-1], atol=1e-9)
    np.testing.assert_allclose(path.at(path.duration)[1], 0.0, atol=1e-9)
    # the joints whose waypoints only rise never fall back between them
    assert np.all(np.diff(samples[:, 3]) >= -1e-12) and np.all(np.diff(samples[:, 1]) >= -1e-12)
    # the sampled derivatives are the positions' derivatives
    np.testing.assert_allclose(np.gradient(samples[:, 3], times), qd[:, 3], atol=2e-3)
    # cruising at the speed asked for where the limits allow: about length / speed
    assert path.speed == pytest.approx(0.08)
    assert stations[-1] / 0.08 < path.duration < stations[-1] / 0.08 + 1.0


def test_a_path_slows_down_where_a_joint_would_exceed_its_limit():
    stations, q = _wrist_path()
    path = plan_path_motion(q, stations, LIMITS, speed=0.5)
    assert path.speed < 0.5
    _, _, qd, qdd = path.sample(1e-3)
    assert np.all(np.abs(qd) <= np.array(LIMITS.velocity) * 1.02)
    assert np.all(np.abs(qdd) <= np.array(LIMITS.acceleration) * 1.05)


def test_bad_paths_are_rejected():
    stations, q = _wrist_path()
    with pytest.raises(InvalidInput, match="two waypoints"):
        plan_path_motion(q[:1], stations[:1], LIMITS, 0.05)
    with pytest.raises(InvalidInput, match="two waypoints"):
        plan_path_motion(q[:, :5], stations, LIMITS, 0.05)
    with pytest.raises(InvalidInput, match="increase"):
        plan_path_motion(q, stations[::-1], LIMITS, 0.05)
    with pytest.raises(InvalidInput, match="finite"):
        plan_path_motion(np.where(q == 0, np.nan, q), stations, LIMITS, 0.05)
    with pytest.raises(InvalidInput, match="speed"):
        plan_path_motion(q, stations, LIMITS, 0.0)
    with pytest.raises(InvalidInput, match="no joint moves"):
        plan_path_motion(np.zeros_like(q), stations, LIMITS, 0.05)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.lists(st.floats(-0.15, 0.15, allow_nan=False), min_size=6, max_size=6),
                min_size=1, max_size=8),
       st.floats(0.01, 0.3))
def test_any_path_respects_the_limits_and_arrives(steps, speed):
    q = np.vstack([np.zeros(6), np.cumsum(steps, axis=0)])
    assume(np.max(np.abs(q)) > 1e-6)
    stations = 0.02 * np.arange(len(q))
    path = plan_path_motion(q, stations, LIMITS, speed)
    _, samples, qd, qdd = path.sample(5e-3)
    assert np.all(np.abs(qd) <= np.array(LIMITS.velocity) * 1.05)
    assert np.all(np.abs(qdd) <= np.array(LIMITS.acceleration) * 1.1)
    np.testing.assert_allclose(samples[-1], q[-1], atol=1e-8)
