"""Shaking an object: loose contents that rattle, their contact impulses, and the sound.

Sect. 3 of the online MLDA paper records the sound of the object shaken in
the hand. Here the sound comes from the physics:

1. a container with contents (``ObjectSpec.rattle``) has a cavity (the
   built-in bottles, cans and boxes with contents collide as walls, see
   :func:`graspling.sim.builtin_objects.hollow_pieces`), and :func:`add_contents` drops
   small loose spheres into it (count, radius, mass, restitution and friction
   from :data:`CONTENTS`);
2. :func:`shake` tilts the held object back and forth about the wrist along
   ruckig trajectories (jerk-limited, within the arm's joint velocity limits),
   so the beads roll and slide from wall to wall;
3. :class:`ImpactRecorder` reads, at every physics step, the normal forces of
   the contacts between every bead and the container, between beads, and
   between the container and the fingers; a contact's impulse is the rise of
   its normal force times the step (a bead resting on the floor stops
   exciting anything; a bead hitting a wall gives one short impulse); the
   fingers count as one grip (their summed normal force), so that contact
   points moving from link to link do not count as knocks, and low-passed
   (:data:`GRIP_TAU`) so that the solver's step-to-step chatter does not either;
4. :func:`synthesize_sound` places every impulse on a 16 kHz time line and
   lets it ring the modes of the container's material and of the bead's
   (damped sinusoids, :data:`MATERIALS`), plus the arm's motor noise, which
   grows with its joint speeds.

An object with nothing inside makes only motor noise and the small knocks of
the fingers; the MFCC path (:func:`graspling.perception.sound.mfcc_frames`) drops
frames below the energy threshold as the paper does.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
import pybullet as pb

from graspling.errors import InvalidInput, SimulationError
from .objects import frame_pose

log = logging.getLogger(__name__)

SAMPLE_RATE = 16000
GRIP_TAU = 0.02      # s, low-pass of the grip force before its rises count as impulses


@dataclass(frozen=True)
class Material:
    """Modal response of a material: mode frequencies (Hz), their relative gains, decay time (s).

    For a container material the frequencies and decay are those of a reference wall,
    ``thickness`` thick with a span ``span`` (m): :func:`object_modes` scales them to an
    object's own wall and size. A contents material (grains, water) is used as it is.
    """

    frequencies: tuple[float, ...]
    gains: tuple[float, ...]
    decay: float
    thickness: float = 0.0
    span: float = 0.035


#: Containers' and contents' materials. Thin metal rings long and high, cardboard
#: thuds short and low, water sloshes low; small hard grains click high and short.
#: The containers' values are for the reference wall (thickness, span 3.5 cm).
MATERIALS: dict[str, Material] = {
    "metal": Material((1850.0, 4100.0, 6900.0), (1.0, 0.7, 0.4), 0.050, thickness=0.0001),
    "plastic": Material((900.0, 2300.0, 4200.0), (1.0, 0.6, 0.3), 0.012, thickness=0.001),
    "glass": Material((2600.0, 5400.0, 8800.0), (1.0, 0.6, 0.4), 0.080, thickness=0.003),
    "ceramic": Material((1400.0, 3300.0, 6100.0), (1.0, 0.6, 0.3), 0.030, thickness=0.005),
    "cardboard": Material((350.0, 900.0, 1900.0), (1.0, 0.5, 0.2), 0.006, thickness=0.001),
    "rubber": Material((200.0, 520.0), (1.0, 0.3), 0.004, thickness=0.005),
    "grain": Material((4500.0, 7200.0), (1.0, 0.6), 0.003),
    "seed": Material((2200.0, 3500.0), (1.0, 0.5), 0.006),
    "acrylic": Material((3800.0, 6000.0), (1.0, 0.5), 0.008),
    "tablet": Material((3200.0, 5600.0), (1.0, 0.5), 0.005),
    "water": Material((150.0, 380.0, 600.0), (1.0, 0.5, 0.3), 0.040),
}

#: A guess of a container's material from its category, for objects whose material is
#: not known (meshes of other libraries); the built-in objects have their own
#: (:data:`graspling.sim.builtin_objects.ACOUSTICS`), and ``spec.metadata["material"]``
#: (with ``"wall_thickness"`` in metres) overrides both.
CONTAINER_MATERIAL = {"can": "metal", "bottle": "plastic", "box": "cardboard", "book": "cardboard",
                      "mug": "ceramic", "bowl": "ceramic", "plate": "ceramic", "cup": "plastic",
                      "ball": "rubber", "marker": "plastic"}


@dataclass(frozen=True)
class Contents:
    """Loose bodies inside a container: how many, their size, mass and surface."""

    count: int
    radius: float          # m
    mass: float            # kg each
    restitution: float
    friction: float
    material: str
    coupling: float = 1.0  # share of an impulse that rings the container (a liquid's is spread out)


#: The rattles of :class:`graspling.sim.objects.ObjectSpec`. Liquid is approximated by a
#: few heavy, dead (no bounce, no friction) spheres: it moves and thuds, low.
CONTENTS: dict[str, Contents] = {
    "rice": Contents(30, 0.003, 0.0004, 0.3, 0.4, "grain"),
    "beans": Contents(16, 0.004, 0.0015, 0.4, 0.5, "seed"),
    "beads": Contents(20, 0.0035, 0.001, 0.6, 0.3, "acrylic"),
    "pills": Contents(20, 0.003, 0.0005, 0.5, 0.3, "tablet"),
    "liquid": Contents(24, 0.004, 0.002, 0.0, 0.0, "water", coupling=0.1),
}


def object_acoustics(spec) -> tuple[str, float | None, float | None]:
    """(material name, wall thickness m or None, span m or None) of an object.

    The material and wall come from ``spec.metadata`` ("material", "wall_thickness"), else
    from the built-in table, else the material is guessed from the category (and the
    wall is the material's reference). The span is the object's own size: the radius of a
    round container, half the geometric mean of a box's two largest sides.
    """
    from .builtin_objects import ACOUSTICS

    meta = spec.metadata or {}
    name, wall = meta.get("material"), meta.get("wall_thickness")
    if name is None and spec.source == "builtin" and spec.name in ACOUSTICS:
        name, wall = ACOUSTICS[spec.name]
    if name is None:
        name = CONTAINER_MATERIAL.get(spec.category, "plastic")
    if name not in MATERIALS or MATERIALS[name].thickness <= 0:
        raise InvalidInput(f"object {spec.name!r}: unknown container material {name!r}; "
                           f"known: {sorted(k for k, m in MATERIALS.items() if m.thickness > 0)}")
    params = meta.get("parameters") or {}
    span = None
    for key in ("r", "rt"):
        if key in params:
            span = float(params[key])
            break
    if span is None and all(k in params for k in ("x", "y", "z")):
        sides = sorted((float(params["x"]), float(params["y"]), float(params["z"])))
        span = 0.5 * math.sqrt(sides[1] * sides[2])
    return name, (None if wall is None else float(wall)), span


def object_modes(material: Material, thickness: float | None = None, span: float | None = None) -> Material:
    """The material's modes for a wall ``thickness`` thick spanning ``span`` (m).

    A thin wall's bending modes scale as f ~ c h / L^2 (thickness h, span L, c from the
    material's stiffness and density): the reference frequencies are multiplied by
    (h / h_ref) (L_ref / L)^2. The decay of a mode follows the material's loss factor
    eta, tau = 1 / (pi eta f), so it shrinks by the same factor. Unknown thickness or
    span leave the reference value.

    >>> m = object_modes(MATERIALS["metal"], thickness=0.0002, span=0.035)
    >>> m.frequencies[0], round(m.decay, 4)
    (3700.0, 0.025)
    """
    h = material.thickness if thickness is None else thickness
    L = material.span if span is None else span
    if not (h > 0 and L > 0 and math.isfinite(h) and math.isfinite(L)):
        raise InvalidInput(f"wall thickness and span must be positive, got {thickness!r}, {span!r}")
    factor = (h / material.thickness) * (material.span / L) ** 2
    return replace(material, frequencies=tuple(f * factor for f in material.frequencies),
                   decay=material.decay / factor, thickness=h, span=L)


def container_material(spec) -> Material:
    """The modes an object rings with: its own material, wall thickness and size.

    Not its category: two objects of one category can be of different materials
    (``can_1`` is aluminium, ``can_3`` a plastic canister) and two of different
    categories of the same material ring alike but for their size and wall.

    >>> from graspling.sim.objects import builtin_library
    >>> lib = builtin_library()
    >>> round(container_material(lib["can_1"]).frequencies[0])     # 0.1 mm aluminium, r 3.3 cm
    2081
    >>> round(container_material(lib["can_3"]).frequencies[0])     # 1.5 mm plastic, r 2.7 cm
    2269
    """
    name, wall, span = object_acoustics(spec)
    return object_modes(MATERIALS[name], wall, span)


def cavity(spec) -> tuple[np.ndarray, np.ndarray]:
    """The box inside a hollow container (object frame, metres): ``(low, high)`` corners.

    Raises
    ------
    InvalidInput
        The object has no cavity (not a built-in bottle, can or box with contents).

    Examples
    --------
    >>> from graspling.sim.objects import builtin_library
    >>> low, high = cavity(builtin_library()["box_1"])     # 9 x 6 x 5 cm, 5 mm walls
    >>> np.round(high - low, 3).tolist()
    [0.08, 0.05, 0.04]
    """
    from .builtin_objects import HOLLOW_CATEGORIES, HOLLOW_WALL

    params = (spec.metadata or {}).get("parameters")
    if spec.source != "builtin" or spec.category not in HOLLOW_CATEGORIES or not params or not spec.rattle:
        raise InvalidInput(f"object {spec.name!r} has no cavity for contents (only built-in bottles, "
                           f"cans and boxes with a rattle have one)")
    w = HOLLOW_WALL
    if spec.category == "box":
        half = np.array([params["x"] / 2 - w, params["y"] / 2 - w])
        return np.r_[-half, w], np.r_[half, params["z"] - w]
    # a cylinder's cavity is a 12-gon (the wall pieces' chords): the inscribed square
    r = (params["r"] - w) * math.cos(math.pi / 12) / math.sqrt(2.0)
    top = 0.65 * params["h"] if spec.category == "bottle" else params["h"] - w
    return np.array([-r, -r, w]), np.array([r, r, top])


def add_contents(client: int, body: int, spec, seed: int = 0) -> list[int]:
    """Put the spec's contents into the placed container ``body``; returns the beads' body ids.

    The beads are laid on a grid inside the cavity, from the floor up, each a
    little jittered (from ``seed``); as many as fit up to ``Contents.count``.
    """
    contents = CONTENTS.get(spec.rattle)
    if contents is None:
        raise InvalidInput(f"object {spec.name!r}: unknown contents {spec.rattle!r}; known: {sorted(CONTENTS)}")
    low, high = cavity(spec)
    r = contents.radius
    pitch = 2.3 * r
    axes = [np.arange(lo + 1.2 * r, hi - 1.2 * r + 1e-9, pitch) for lo, hi in zip(low, high)]
    if any(a.size == 0 for a in axes):
        raise InvalidInput(f"object {spec.name!r}: beads of radius {r} m do not fit its cavity")
    grid = np.array([(x, y, z) for z in axes[2] for x in axes[0] for y in axes[1]])[: contents.count]
    rng = np.random.default_rng(seed)
    grid = grid + rng.uniform(-0.1, 0.1, grid.shape) * r
    position, quaternion = frame_pose(body, client)
    R = np.asarray(pb.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
    shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=r, physicsClientId=client)
    beads = []
    for local in grid:
        world = np.asarray(position) + R @ local
        bead = pb.createMultiBody(contents.mass, shape, -1, world.tolist(), physicsClientId=client)
        pb.changeDynamics(bead, -1, restitution=contents.restitution, lateralFriction=contents.friction,
                          rollingFriction=1e-5, spinningFriction=1e-5, ccdSweptSphereRadius=0.8 * r,
                          physicsClientId=client)
        beads.append(bead)
    # restitution is the product of both surfaces' in Bullet: the container's must be set too
    if contents.restitution > 0:
        pb.changeDynamics(body, -1, restitution=max(spec.restitution, 0.5), physicsClientId=client)
    log.debug("%s: %d beads of %s inside", spec.name, len(beads), spec.rattle)
    return beads


def remove_contents(client: int, beads) -> None:
    for bead in beads:
        pb.removeBody(int(bead), physicsClientId=client)


@dataclass
class Impacts:
    """Contact impulses of a shake: per event its time (s), impulse (N s) and kind.

    ``kind`` is 0 bead-container, 1 bead-bead, 2 container-finger. ``motor_speed``
    is the sum of the arm's absolute joint speeds (rad/s) at every step.
    """

    times: np.ndarray
    impulses: np.ndarray
    kinds: np.ndarray
    step_times: np.ndarray
    motor_speed: np.ndarray
    time_step: float

    KINDS = ("bead-container", "bead-bead", "container-finger")

    def energy(self, kind: int | None = None) -> float:
        """Sum of squared impulses (N^2 s^2), of one kind or all."""
        sel = self.impulses if kind is None else self.impulses[self.kinds == kind]
        return float(np.sum(sel ** 2))

    @property
    def duration(self) -> float:
        return float(self.step_times[-1]) if self.step_times.size else 0.0


class ImpactRecorder:
    """Reads the contact impulses of a held container and its beads at every step.

    Parameters
    ----------
    client : pybullet client
    container : body id of the shaken object
    beads : body ids of its contents (may be empty)
    arm : the JacoArm holding it (its body is the hand; its joint speeds make motor
        noise), or ``None`` for a container moved by other means (no fingers, no motors)
    """

    def __init__(self, client: int, container: int, beads, arm=None) -> None:
        self.client = client
        self.container = int(container)
        self.beads = [int(b) for b in beads]
        self._bead_set = set(self.beads)
        self.arm = arm
        self.hand = None if arm is None else arm.body
        self.time_step = (arm.time_step if arm is not None else
                          float(pb.getPhysicsEngineParameters(physicsClientId=client)["fixedTimeStep"]))
        self._last: dict[tuple[int, int], float] = {}
        self._events: list[tuple[float, float, int]] = []
        self._steps: list[float] = []
        self._speed: list[float] = []
        self._t = 0.0
        self.recording = False

    def start(self) -> None:
        """Begin recording; the contacts as they are now are the baseline, not impacts."""
        self._events, self._steps, self._speed, self._t = [], [], [], 0.0
        self._last = {k: v[0] for k, v in self._forces().items()}
        self.recording = True

    def _forces(self) -> dict[tuple[int, int], tuple[float, int]]:
        forces: dict[tuple[int, int], tuple[float, int]] = {}
        for bead in self.beads:
            for c in pb.getContactPoints(bodyA=bead, physicsClientId=self.client):
                other = c[2]
                if other == self.container:
                    kind = 0
                elif other in self._bead_set:
                    if other < bead:      # each bead pair once
                        continue
                    kind = 1
                else:
                    continue
                key = (bead, other)
                forces[key] = (forces.get(key, (0.0, kind))[0] + c[9], kind)
        contacts = () if self.hand is None else pb.getContactPoints(
            bodyA=self.container, bodyB=self.hand, physicsClientId=self.client)
        for c in contacts:
            # the grip as a whole: contact points hopping between finger links keep
            # the total, so only a real change of the squeeze counts
            key = (self.container, self.hand)
            forces[key] = (forces.get(key, (0.0, 2))[0] + c[9], 2)
        return forces

    def sample(self) -> None:
        """Record the impulses of the step just taken (call after every physics step)."""
        if not self.recording:
            return
        dt = self.time_step
        self._t += dt
        forces = self._forces()
        # The grip's force chatters from step to step (the solver sharing the
        # squeeze between contact points); a real squeeze change or knock lasts
        # longer than a few ms, so the grip is low-passed (tau = GRIP_TAU) first.
        grip_key = (self.container, self.hand)
        if grip_key in forces or grip_key in self._last:
            raw = forces.get(grip_key, (0.0, 2))[0]
            alpha = dt / (GRIP_TAU + dt)
            forces[grip_key] = (self._last.get(grip_key, raw) + alpha * (raw - self._last.get(grip_key, raw)), 2)
        for key, (force, kind) in forces.items():
            rise = force - self._last.get(key, 0.0)
            if rise > 0.0:
                self._events.append((self._t, rise * dt, kind))
        self._last = {k: v[0] for k, v in forces.items()}
        self._steps.append(self._t)
        self._speed.append(0.0 if self.arm is None else float(np.abs(self.arm.joint_velocities()).sum()))

    def wrap(self, step: Callable[[], None]) -> Callable[[], None]:
        def stepped() -> None:
            step()
            self.sample()
        return stepped

    def stop(self) -> Impacts:
        self.recording = False
        if not self._steps:
            raise SimulationError("the impact recorder saw no step (was the world stepped?)")
        ev = np.asarray(self._events, dtype=np.float64).reshape(-1, 3)
        return Impacts(ev[:, 0], ev[:, 1], ev[:, 2].astype(np.int64), np.asarray(self._steps),
                       np.asarray(self._speed), self.time_step)


def shake(arm, step: Callable[[], None], cycles: int = 3, amplitude: float = 0.5, joint: int = 4,
          acceleration: float = 4.0, jerk: float = 40.0) -> None:
    """Tilt the wrist ``joint`` by +-``amplitude`` rad ``cycles`` times, then back.

    Each swing is one ruckig trajectory within the arm's joint velocity limits
    (Kinova's); a shake accelerates harder than a transit motion, so the
    acceleration and jerk bounds are raised to ``acceleration`` (rad/s^2) and
    ``jerk`` (rad/s^3).
    """
    from .motion import MotionLimits, plan_joint_motion

    if cycles < 1 or not amplitude > 0:
        raise InvalidInput(f"shake: cycles must be >= 1 and amplitude > 0, got {cycles}, {amplitude}")
    limits = MotionLimits(arm.limits.velocity, tuple(max(a, acceleration) for a in arm.limits.acceleration),
                          tuple(max(j, jerk) for j in arm.limits.jerk))
    centre = arm.target
    lower, upper = arm.lower[joint], arm.upper[joint]
    for sign in [s for _ in range(cycles) for s in (1.0, -1.0)] + [0.0]:
        q = centre.copy()
        q[joint] = float(np.clip(centre[joint] + sign * amplitude, lower, upper))
        arm.follow(plan_joint_motion(arm.target, q, limits), step)


def _modal_response(material: Material, rng: np.random.Generator, sample_rate: int,
                    detune: float = 0.03) -> np.ndarray:
    """Impulse response of a material: sum of damped sinusoids (its modes)."""
    n = int(6 * material.decay * sample_rate) + 1
    t = np.arange(n) / sample_rate
    h = np.zeros(n)
    for f, g in zip(material.frequencies, material.gains):
        f = f * (1.0 + detune * rng.standard_normal())
        if f >= sample_rate / 2:
            continue
        # higher modes decay faster (as in struck plates): tau ~ decay * f0 / f
        tau = material.decay * material.frequencies[0] / f
        h += g * np.exp(-t / tau) * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    return h


def synthesize_sound(impacts: Impacts, container: Material, contents: Material | None,
                     sample_rate: int = SAMPLE_RATE, seed: int = 0, impact_gain: float = 2000.0,
                     motor_noise: float = 0.004, grip_share: float = 0.02,
                     coupling: float = 1.0) -> np.ndarray:
    """The shake's sound: every impulse rings the modes, plus motor noise.

    A bead hitting the container rings both the container's and the bead's
    modes; two beads ring the bead's; a finger knocking the container rings
    the container's (``grip_share`` of its impulse); ``coupling`` scales what
    the contents pass on (a liquid's blow is spread over time and rings little). Each impulse lands at a random instant within its physics
    step (so the 240 Hz step rate does not show as a tone). ``impact_gain``
    converts N s into signal amplitude; motor noise is broadband, low-passed,
    at ``motor_noise`` x the arm's summed joint speed (rad/s).

    Returns a float32 signal in [-1, 1] at ``sample_rate``.
    """
    from scipy.signal import fftconvolve, lfilter

    rng = np.random.default_rng(seed)
    n = max(int(math.ceil(impacts.duration * sample_rate)) + 1, 512)
    excite_container = np.zeros(n)
    excite_contents = np.zeros(n)
    if impacts.times.size:
        instants = impacts.times - impacts.time_step * rng.uniform(0.0, 1.0, impacts.times.size)
        index = np.clip((instants * sample_rate).astype(int), 0, n - 1)
        # the grip's force changes are mostly slow squeezes, not knocks: a small
        # share of them rings the container
        for kind, container_share, contents_share in ((0, coupling, 0.5 * coupling), (1, 0.0, coupling),
                                                      (2, grip_share, 0.0)):
            sel = impacts.kinds == kind
            np.add.at(excite_container, index[sel], container_share * impacts.impulses[sel])
            np.add.at(excite_contents, index[sel], contents_share * impacts.impulses[sel])
    sound = fftconvolve(excite_container, _modal_response(container, rng, sample_rate))[:n]
    if contents is not None and excite_contents.any():
        sound += fftconvolve(excite_contents, _modal_response(contents, rng, sample_rate))[:n]
    sound *= impact_gain
    speed = np.interp(np.arange(n) / sample_rate, impacts.step_times, impacts.motor_speed) \
        if impacts.step_times.size > 1 else np.zeros(n)
    noise = lfilter([0.3], [1.0, -0.7], rng.standard_normal(n))     # a motor's low-heavy hiss
    sound += motor_noise * speed * noise
    return np.tanh(sound).astype(np.float32)    # the microphone saturates softly


@dataclass
class ShakeRecord:
    """What a shake gave: the impulses, the sound, and how many beads rattled."""

    impacts: Impacts
    sound: np.ndarray
    n_beads: int
    sample_rate: int = SAMPLE_RATE
    extras: dict = field(default_factory=dict)
