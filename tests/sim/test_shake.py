"""Shaking: loose contents in a container's cavity, their contact impulses, modal sound."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pybullet as pb
import pytest

from graspling.errors import InvalidInput
from graspling.sim.builtin_objects import HOLLOW_WALL
from graspling.sim.motion import MotionLimits, plan_joint_motion
from graspling.sim.objects import builtin_library, create_body, frame_pose
from graspling.sim.shake import (CONTENTS, MATERIALS, ImpactRecorder, Impacts, add_contents, cavity,
                       container_material, synthesize_sound)

DT = 1.0 / 240.0


def _floating(spec, with_contents: bool, seed: int = 0):
    """The container held in the air by a fixed constraint (a hand that cannot slip)."""
    client = pb.connect(pb.DIRECT)
    pb.setGravity(0, 0, -9.81, physicsClientId=client)
    pb.setTimeStep(DT, physicsClientId=client)
    body = create_body(spec, client, (0.0, 0.0, 0.3))
    centre = [0.0, 0.0, 0.05]           # the held point, 5 cm above the centre of mass
    holder = pb.createConstraint(body, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], centre, [0.0, 0.0, 0.35],
                                 physicsClientId=client)
    pb.changeConstraint(holder, maxForce=500.0, physicsClientId=client)
    beads = add_contents(client, body, spec, seed=seed) if with_contents else []
    for _ in range(72):
        pb.stepSimulation(physicsClientId=client)
    return client, body, holder, beads


def _tilt_shake(client, holder, recorder, cycles=2, amplitude=0.6):
    """Tilt about x by +-amplitude along 1-DOF ruckig profiles, recording every step."""
    limits = MotionLimits((1.5,), (10.0,), (100.0,))
    angle = 0.0
    for target in [s * amplitude for _ in range(cycles) for s in (1.0, -1.0)] + [0.0]:
        _, q, _, _ = plan_joint_motion([angle], [target], limits).sample(DT)
        for value in q[:, 0]:
            quat = pb.getQuaternionFromEuler([float(value), 0.0, 0.0])
            pb.changeConstraint(holder, [0.0, 0.0, 0.35], quat, maxForce=500.0, physicsClientId=client)
            pb.stepSimulation(physicsClientId=client)
            recorder.sample()
        angle = target


def _bead_offsets(client, body, beads):
    # from the container's object frame (its bottom centre), where the cavity is measured
    position, quaternion = frame_pose(body, client)
    R = np.asarray(pb.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
    return np.array([R.T @ (np.asarray(pb.getBasePositionAndOrientation(b, physicsClientId=client)[0])
                            - position) for b in beads])


@pytest.fixture(scope="module")
def library():
    return builtin_library()


def test_cavity_holds_the_contents_and_only_containers_have_one(library):
    low, high = cavity(library["can_2"])
    assert np.all(high > low) and low[2] > 0 and high[2] < 0.105
    with pytest.raises(InvalidInput, match="no cavity"):
        cavity(library["mug_1"])
    with pytest.raises(InvalidInput, match="no cavity"):
        cavity(library["can_3"])         # the empty can is solid


def test_beads_rattle_inside_and_make_impacts(library):
    spec = library["can_2"]
    client, body, holder, beads = _floating(spec, True)
    try:
        assert len(beads) == CONTENTS["beans"].count
        recorder = ImpactRecorder(client, body, beads)
        recorder.start()
        _tilt_shake(client, holder, recorder)
        impacts = recorder.stop()
        # the beads hit the walls again and again, and never leave the cavity
        walls = impacts.kinds == 0
        assert walls.sum() > 200 and impacts.energy(0) > 0
        low, high = cavity(spec)
        offsets = _bead_offsets(client, body, beads)
        r, inner = CONTENTS["beans"].radius, spec.metadata["parameters"]["r"] - HOLLOW_WALL
        assert np.all(np.hypot(offsets[:, 0], offsets[:, 1]) < inner - 0.9 * r)
        assert np.all(offsets[:, 2] > low[2] + 0.9 * r) and np.all(offsets[:, 2] < high[2] - 0.9 * r)
    finally:
        pb.disconnect(client)


def test_contents_make_a_louder_shake_than_the_same_container_empty(library):
    spec = library["box_3"]
    energies, sounds = {}, {}
    for with_contents in (True, False):
        client, body, holder, beads = _floating(spec, with_contents)
        try:
            recorder = ImpactRecorder(client, body, beads)
            recorder.start()
            _tilt_shake(client, holder, recorder)
            impacts = recorder.stop()
        finally:
            pb.disconnect(client)
        impacts.motor_speed[:] = 1.0           # the same motor noise for both
        energies[with_contents] = impacts.energy()
        contents = MATERIALS[CONTENTS[spec.rattle].material] if with_contents else None
        sounds[with_contents] = synthesize_sound(impacts, container_material(spec), contents, seed=0)
    assert energies[True] > 0 and energies[False] == 0.0
    rms = {k: float(np.sqrt(np.mean(v.astype(np.float64) ** 2))) for k, v in sounds.items()}
    assert rms[True] > 5 * rms[False]


def _impacts(times, impulses, kinds, duration=1.0):
    steps = np.arange(1, int(duration / DT) + 1) * DT
    return Impacts(np.asarray(times, float), np.asarray(impulses, float), np.asarray(kinds),
                   steps, np.zeros(steps.size), DT)


def _peak_frequency(y, rate=16000):
    spectrum = np.abs(np.fft.rfft(y.astype(np.float64)))
    return float(np.fft.rfftfreq(y.size, 1 / rate)[np.argmax(spectrum)])


def test_an_impact_rings_the_materials_modes():
    hit = _impacts([0.1], [1e-3], [0])
    metal = synthesize_sound(hit, MATERIALS["metal"], None, seed=1)
    cardboard = synthesize_sound(hit, MATERIALS["cardboard"], None, seed=1)
    assert _peak_frequency(metal) == pytest.approx(1850.0, rel=0.1)
    assert _peak_frequency(cardboard) == pytest.approx(350.0, rel=0.1)
    # metal rings longer: more of its energy comes after 20 ms
    tail = lambda y: float(np.sum(y[int(0.12 * 16000):] ** 2) / np.sum(y ** 2))
    assert tail(metal) > 5 * tail(cardboard)
    # nothing before the impact
    assert np.abs(metal[: int(0.09 * 16000)]).max() < 1e-6
    silent = synthesize_sound(_impacts([], [], []), MATERIALS["metal"], None, seed=1)
    assert np.abs(silent).max() == 0.0


def test_unknown_contents_are_rejected(library):
    spec = replace(library["can_2"], rattle="marbles")
    with pytest.raises(InvalidInput, match="unknown contents"):
        add_contents(0, 0, spec)


def test_hollow_containers_keep_their_outside():
    from graspling.sim.builtin_objects import builtin_shapes, hull

    for shape in builtin_shapes(["bottle", "can", "box"]):
        vertices = np.vstack([p.vertices for p in shape.collision])
        if shape.rattle:
            assert len(shape.collision) > 1           # walls around a cavity
        solid = hull(shape.visual.vertices).vertices
        np.testing.assert_allclose(vertices.min(axis=0), solid.min(axis=0), atol=1e-3)
        np.testing.assert_allclose(vertices.max(axis=0), solid.max(axis=0), atol=1e-3)


def test_sound_modes_come_from_each_object_not_its_category(library):
    from graspling.sim.shake import object_acoustics

    names = {s.name: s for s in library}
    material = {n: object_acoustics(s)[0] for n, s in names.items()}
    # materials cross categories, and one category holds several materials
    plastic = {n.rsplit("_", 1)[0] for n, m in material.items() if m == "plastic"}
    assert {"bottle", "can", "box", "cup"} <= plastic
    for category in ("can", "bottle", "box", "mug"):
        assert len({m for n, m in material.items() if n.startswith(category + "_")}) > 1
    # the two plastic bottles of different wall and size ring at different pitches
    f1 = container_material(names["bottle_1"]).frequencies[0]
    f3 = container_material(names["bottle_3"]).frequencies[0]
    assert f3 > 2 * f1
    # the same material keeps its mode ratios whatever the object
    ratios = lambda n: np.array(container_material(names[n]).frequencies) / container_material(names[n]).frequencies[0]
    np.testing.assert_allclose(ratios("bottle_1"), ratios("box_3"))


def test_object_modes_follow_the_thin_wall_bending_law():
    from graspling.errors import InvalidInput
    from graspling.sim.shake import object_modes

    metal = MATERIALS["metal"]
    ref = object_modes(metal)
    assert ref.frequencies == metal.frequencies
    thick = object_modes(metal, thickness=2 * metal.thickness)
    wide = object_modes(metal, span=2 * metal.span)
    np.testing.assert_allclose(thick.frequencies, 2 * np.array(metal.frequencies))   # f ~ h
    np.testing.assert_allclose(wide.frequencies, np.array(metal.frequencies) / 4)    # f ~ 1 / L^2
    assert thick.decay == pytest.approx(metal.decay / 2)                              # tau ~ 1 / f
    with pytest.raises(InvalidInput, match="positive"):
        object_modes(metal, thickness=0.0)


def test_unknown_container_material_is_named(library):
    import dataclasses

    from graspling.errors import InvalidInput

    spec = next(iter(library))
    odd = dataclasses.replace(spec, metadata={**(spec.metadata or {}), "material": "cheese"})
    with pytest.raises(InvalidInput, match="unknown container material 'cheese'"):
        container_material(odd)
