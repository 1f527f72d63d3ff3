"""The tactile array: taxels on the finger pads, their load series, and Eq. 1 per taxel."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspling.errors import InvalidConfig, InvalidInput
from graspling.perception.haptic import arctan_model, taxel_features
from graspling.sim.arm import TOP_DOWN, JacoArm, step_function
from graspling.sim.hand import JacoHand
from graspling.sim.objects import ObjectSpec
from graspling.sim.tactile import TactileArray, TactileConfig, TaxelLayout, bilinear_weights

CENTRE = np.array([0.45, 0.0])


@settings(max_examples=60, deadline=None)
@given(st.floats(-0.01, 0.06), st.floats(-0.015, 0.015))
def test_bilinear_weights_share_the_whole_load(x, z):
    index, weight = bilinear_weights(np.array([x]), np.array([z]), 0.05, 0.022, 3, 2)
    assert weight.sum() == pytest.approx(1.0) and np.all(weight >= -1e-12)
    assert np.all((index >= 0) & (index < 6))


def test_a_load_on_a_taxel_centre_goes_to_that_taxel():
    layout = TaxelLayout.default()
    assert layout.n_taxels == 36 and layout.grid == (3, 2)
    x, z = layout.centres[4]          # finger 1 proximal, x2 z0
    index, weight = bilinear_weights(np.array([x]), np.array([z]), 0.050, 0.022, 3, 2)
    load = np.zeros(6)
    np.add.at(load, index[0], weight[0])
    assert load[4] == pytest.approx(1.0) and layout.names[4] == "finger 1 proximal x2 z0"
    with pytest.raises(InvalidConfig):
        TactileConfig(taxels_along=0)


def _grasp(softness: float | None):
    """Close the hand on a 6 x 6 x 8 cm box, hard or with a spec's soft contact."""
    client = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, -9.81, physicsClientId=client)
        pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client),
                           physicsClientId=client)
        arm = JacoArm(client)
        half = (0.03, 0.03, 0.04)
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
        box = pb.createMultiBody(0.2, shape, -1, [*CENTRE, half[2]], physicsClientId=client)
        pb.changeDynamics(box, -1, lateralFriction=1.0, physicsClientId=client)
        if softness:
            spec = ObjectSpec("box", "box", "unused.obj", mass=0.2, softness=softness)
            stiffness, damping = spec.contact_parameters()
            pb.changeDynamics(box, -1, contactStiffness=stiffness, contactDamping=damping,
                              physicsClientId=client)
        arm.reset(arm.inverse_kinematics([*CENTRE, half[2] + 0.01], TOP_DOWN))
        step = step_function(client)
        for _ in range(60):
            step()
        closing, series = TactileArray(arm).record_grasp(JacoHand(arm), step)
        arm.close()
        return closing, series
    finally:
        pb.disconnect(client)


@pytest.fixture(scope="module")
def grasps():
    return {"hard": _grasp(None), "soft": _grasp(0.7)}


def test_the_taxels_feel_the_grasp_on_the_inner_pads(grasps):
    closing, series = grasps["hard"]
    assert closing.holding
    assert series.forces.shape == (series.times.size, 36)
    assert np.all(series.forces >= 0)
    touched = series.touched(0.05)
    # every finger presses on the box: touched taxels on all three fingers
    assert set(series.layout.finger[touched].tolist()) == {1, 2, 3}
    # nothing touches before the fingers arrive, and the hold keeps the load
    assert series.forces[:20].max() == 0.0
    assert series.forces[-1, touched].sum() > 5.0
    # recorded through the close and the 0.5 s hold
    assert series.times[-1] == pytest.approx(closing.duration + 0.5, abs=0.01)


def test_a_soft_object_loads_its_taxels_more_slowly(grasps):
    b = {}
    for name, (_, series) in grasps.items():
        features, params, taxels = taxel_features(series.times, series.forces)
        touched = np.isfinite(params[:, 0])
        assert np.all(features[~touched] == 0.0)
        b[name] = float(np.median(features[touched, 1]))
    # Eq. 1's b (how fast the load rises) is smaller on the soft object: its
    # contact stiffness (1e2.9 N/m) lets the pads sink in
    assert b["soft"] < 0.7 * b["hard"]


def test_taxel_features_fit_eq_1_and_leave_untouched_taxels_out():
    t = np.arange(1, 361) / 240.0
    loads = np.column_stack([arctan_model(t, 1.5, 10.0, -0.7, 2.3), np.full(t.size, 0.01)])
    features, params, taxels = taxel_features(t, loads)
    np.testing.assert_allclose(params[0], [1.5, 10.0, -0.7, 2.3], rtol=0.05, atol=0.02)
    assert features[1].tolist() == [0.0, 0.0] and taxels.tolist() == [0, 1]
    kept, _, taxels = taxel_features(t, loads, untouched="drop")
    assert kept.shape == (1, 2) and taxels.tolist() == [0]
    # a step within one sample: b is capped at the sampling rate
    step = np.column_stack([(t > 0.5).astype(float) * 3.0])
    assert taxel_features(t, step)[0][0, 1] == pytest.approx(240.0)
    with pytest.raises(InvalidInput, match="untouched"):
        taxel_features(t, loads, untouched="maybe")
    with pytest.raises(InvalidInput, match="forces"):
        taxel_features(t, loads[:10])
    with pytest.raises(InvalidInput, match="NaN"):
        taxel_features(t, np.full((t.size, 1), np.nan))
