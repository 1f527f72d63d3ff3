"""Graspling's own JACO-style arm model, a URDF generated in code.

The kinematic facts (joint origins and axes, joint limits, velocity and torque
limits, link masses and centres of mass, finger placement) are those of Kinova's
JACO2 6-DOF non-spherical arm with a 3-finger hand, ``j2n6s300``, as written in
Kinova's description (``j2n6s300.xacro``, ``kinova_finger_set.xacro``,
``kinova_common.xacro``, ``kinova_inertial.xacro``). The geometry is our own:
each link is a cylinder from its joint to the next one, sized from the bounds of
Kinova's meshes, and each finger phalanx is a box, so the model needs no mesh
files. The hand carries one extra fixed frame, ``grasp_frame``: the point held
between the fingertips, with z along the approach (palm towards object) and y
along the closing direction, the convention of :class:`graspling.grasping.types.Grasp`.

Kinova's own model can be converted from its xacro with
:func:`kinova_urdf_from_xacro` for users who have the description.

Examples
--------
>>> path = jaco_urdf_path()
>>> path.suffix
'.urdf'
>>> [j.name for j in ARM_JOINTS][:2]
['joint_1', 'joint_2']
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from graspling.errors import ObjectLoadError
from graspling.paths import cache_dir as user_cache_dir

PI = math.pi


@dataclass(frozen=True)
class JointSpec:
    """One joint of the model: where it sits in its parent link and what it allows.

    ``origin_xyz``/``origin_rpy`` place the child frame in the parent frame (URDF
    convention: rpy are fixed-axis roll, pitch, yaw). Limits in rad, rad/s, N m.
    """

    name: str
    parent: str
    child: str
    origin_xyz: tuple[float, float, float]
    origin_rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float
    upper: float
    velocity: float
    effort: float


@dataclass(frozen=True)
class LinkSpec:
    """Mass properties from ``kinova_inertial.xacro`` and the collision radius
    taken from the bounds of Kinova's mesh of the link."""

    name: str
    mass: float
    com: tuple[float, float, float]
    radius: float


# --- j2n6s300.xacro: joints 1..6 (continuous joints get the xacro's +-2 pi) ----------
ARM_JOINTS: tuple[JointSpec, ...] = (
    JointSpec("joint_1", "link_base", "link_1", (0.0, 0.0, 0.15675), (0.0, PI, 0.0),
              (0.0, 0.0, 1.0), -2 * PI, 2 * PI, math.radians(36), 40.0),
    JointSpec("joint_2", "link_1", "link_2", (0.0, 0.0016, -0.11875), (-PI / 2, 0.0, PI),
              (0.0, 0.0, 1.0), math.radians(47), math.radians(313), math.radians(36), 80.0),
    JointSpec("joint_3", "link_2", "link_3", (0.0, -0.410, 0.0), (0.0, PI, 0.0),
              (0.0, 0.0, 1.0), math.radians(19), math.radians(341), math.radians(36), 40.0),
    JointSpec("joint_4", "link_3", "link_4", (0.0, 0.2073, -0.0114), (-PI / 2, 0.0, PI),
              (0.0, 0.0, 1.0), -2 * PI, 2 * PI, math.radians(48), 20.0),
    JointSpec("joint_5", "link_4", "link_5", (0.0, -0.03703, -0.06414), (PI / 3, 0.0, PI),
              (0.0, 0.0, 1.0), -2 * PI, 2 * PI, math.radians(48), 20.0),
    JointSpec("joint_6", "link_5", "link_6", (0.0, -0.03703, -0.06414), (PI / 3, 0.0, PI),
              (0.0, 0.0, 1.0), -2 * PI, 2 * PI, math.radians(48), 20.0),
)

#: Kinova's ``end_effector`` frame in the hand link (``joint_end_effector``).
KINOVA_END_EFFECTOR_XYZ = (0.0, 0.0, -0.16)
KINOVA_END_EFFECTOR_RPY = (PI, 0.0, PI / 2)

# --- kinova_finger_set.xacro (kinova_3fingers) and kinova_common.xacro (kinova_finger) ---
_FINGER_ORIGINS = (
    ((0.00279, 0.03126, -0.11467), (-1.7047873384941834, 0.6476144647144773, 1.67317415161155)),
    ((0.02226, -0.02707, -0.11482), (-1.570796327, 0.649262481663582, -1.38614049188413)),
    ((-0.02226, -0.02707, -0.11482), (-1.570796327, 0.649262481663582, -1.75545216211587)),
)
FINGER_JOINTS: tuple[JointSpec, ...] = tuple(
    JointSpec(f"joint_finger_{i + 1}", "link_6", f"link_finger_{i + 1}", xyz, rpy,
              (0.0, 0.0, 1.0), 0.0, 1.51, 1.0, 2.0)
    for i, (xyz, rpy) in enumerate(_FINGER_ORIGINS))
FINGER_TIP_JOINTS: tuple[JointSpec, ...] = tuple(
    JointSpec(f"joint_finger_tip_{i + 1}", f"link_finger_{i + 1}", f"link_finger_tip_{i + 1}",
              (0.044, -0.003, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.0, 2.0, 1.0, 2.0)
    for i in range(3))

# --- kinova_inertial.xacro masses and centres of mass; radii from the STL bounds ---------
ARM_LINKS: dict[str, LinkSpec] = {
    "link_base": LinkSpec("link_base", 0.46784, (0.0, 0.0, 0.1255), 0.0413),
    "link_1": LinkSpec("link_1", 0.7477, (0.0, -0.002, -0.0605), 0.0413),
    "link_2": LinkSpec("link_2", 0.99, (0.0, -0.2065, -0.01), 0.0413),
    "link_3": LinkSpec("link_3", 0.6763, (0.0, 0.081, -0.0086), 0.0413),
    "link_4": LinkSpec("link_4", 0.426367, (0.0, -0.037, -0.0642), 0.0315),
    "link_5": LinkSpec("link_5", 0.426367, (0.0, -0.037, -0.0642), 0.0315),
    "link_6": LinkSpec("link_6", 0.99, (0.0, 0.0, -0.06), 0.04),
}
# Phalanges, in the finger joint's frame: length along x, the pad on the +y side
# (a positive joint angle swings the finger towards +y, i.e. closes it). Sizes from
# the bounds of finger_proximal.STL / finger_distal.STL; Kinova gives 10 g each, we
# use 30 g so that the 2 N m finger motors do not meet a stiff, near-massless chain.
PROXIMAL_SIZE = (0.050, 0.018, 0.022)
PROXIMAL_Y_RANGE = (-0.013, 0.005)
DISTAL_SIZE = (0.042, 0.016, 0.022)
DISTAL_Y_RANGE = (-0.011, 0.005)
PHALANX_MASS = 0.03
PALM_DEPTH = 0.105          # the palm's cylinder ends a little above the finger knuckles

#: Where the hand holds an object: on the hand's axis, ``GRASP_DEPTH`` below the
#: wrist flange (link_6 origin). Chosen from the model's finger geometry: the distal
#: pads of the three fingers meet near this depth when the hand closes on a 5-8 cm
#: object (finger 1 faces fingers 2 and 3 across y). Kinova's end_effector is at 0.16 m.
GRASP_DEPTH = 0.180
#: grasp_frame axes in link_6: x = -x6, y = y6 (closing), z = -z6 (approach).
GRASP_FRAME_RPY = (0.0, PI, 0.0)

#: Default lateral friction of the fingers' pads (rubber on plastic is about 1).
FINGER_FRICTION = 1.2

#: The arm's "ready" configuration used as IK rest pose: hand above the table,
#: pointing down at (0.40, 0, 0.25), elbow up (found by IK on this model; Kinova's
#: own "home" faces sideways).
READY_POSE = (2.990, 3.549, 1.402, -0.319, 1.166, -0.470)

#: Out of the world camera's view (it looks over the base at the table): the hand
#: parked behind the base at (-0.30, 0, 0.35); only the shoulder stays in the image.
PARK_POSE = (2.449, 0.988, 1.335, -1.712, 2.244, 0.494)

ARM_JOINT_NAMES = tuple(j.name for j in ARM_JOINTS)
FINGER_JOINT_NAMES = tuple(j.name for j in FINGER_JOINTS)
FINGER_TIP_JOINT_NAMES = tuple(j.name for j in FINGER_TIP_JOINTS)


# --- URDF writing ---------------------------------------------------------------------
def _f(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def _cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float, float]:
    """Principal inertia of a solid cylinder along z (the formula of kinova_inertial.xacro)."""
    side = mass * (3 * radius ** 2 + length ** 2) / 12.0
    return side, side, 0.5 * mass * radius ** 2


def _box_inertia(mass: float, size) -> tuple[float, float, float]:
    x, y, z = size
    return mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12


def _segment_rpy(direction: np.ndarray) -> tuple[float, float, float]:
    """rpy turning the z axis onto ``direction`` (URDF fixed-axis order = scipy 'xyz')."""
    d = direction / np.linalg.norm(direction)
    rotation, _ = Rotation.align_vectors([d], [[0.0, 0.0, 1.0]])
    return tuple(rotation.as_euler("xyz"))


def _inertial(mass: float, com, inertia) -> str:
    ixx, iyy, izz = inertia
    return (f'    <inertial><origin xyz="{_f(com)}" rpy="0 0 0"/><mass value="{mass:.9g}"/>'
            f'<inertia ixx="{ixx:.9g}" ixy="0" ixz="0" iyy="{iyy:.9g}" iyz="0" izz="{izz:.9g}"/>'
            f'</inertial>\n')


def _shape(kind: str, xyz, rpy, geometry: str, rgba: str) -> str:
    origin = f'<origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/>'
    visual = (f'    <visual>{origin}<geometry>{geometry}</geometry>'
              f'<material name="{kind}"><color rgba="{rgba}"/></material></visual>\n')
    return visual + f'    <collision>{origin}<geometry>{geometry}</geometry></collision>\n'


_ARM_RGBA = "0.16 0.17 0.19 1"
_RING_RGBA = "0.70 0.72 0.78 1"
_PAD_RGBA = "0.30 0.30 0.32 1"


def _arm_link_xml(spec: LinkSpec, next_origin) -> str:
    """A link as a cylinder from its joint (frame origin) to the next joint's origin."""
    parts = [f'  <link name="{spec.name}">\n']
    start = np.zeros(3)
    if spec.name == "link_base":
        end = np.asarray(ARM_JOINTS[0].origin_xyz)
    elif spec.name == "link_6":
        end = np.array([0.0, 0.0, -PALM_DEPTH])
    else:
        end = np.asarray(next_origin, float)
    length = float(np.linalg.norm(end - start))
    parts.append(_shape("carbon", (start + end) / 2, _segment_rpy(end - start),
                        f'<cylinder radius="{spec.radius}" length="{length:.6g}"/>', _ARM_RGBA))
    if spec.name not in ("link_base", "link_6"):
        # the actuator ring around the joint axis (z of the link frame)
        parts.append(_shape("ring", (0, 0, 0), (0, 0, 0),
                            f'<cylinder radius="{spec.radius + 0.002}" length="0.023"/>', _RING_RGBA))
    parts.append(_inertial(spec.mass, spec.com, _cylinder_inertia(spec.mass, spec.radius, length)))
    parts.append("  </link>\n")
    return "".join(parts)


def _phalanx_xml(name: str, size, y_range, friction: float) -> str:
    centre = (size[0] / 2, (y_range[0] + y_range[1]) / 2, 0.0)
    geometry = f'<box size="{_f(size)}"/>'
    return (f'  <link name="{name}">\n'
            + _shape("pad", centre, (0, 0, 0), geometry, _PAD_RGBA)
            + _inertial(PHALANX_MASS, centre, _box_inertia(PHALANX_MASS, size))
            + f'    <contact><lateral_friction value="{friction:.6g}"/>'
              f'<spinning_friction value="0.002"/><rolling_friction value="0.0"/></contact>\n'
            + "  </link>\n")


def _joint_xml(spec: JointSpec, kind: str = "revolute") -> str:
    return (f'  <joint name="{spec.name}" type="{kind}">\n'
            f'    <parent link="{spec.parent}"/><child link="{spec.child}"/>\n'
            f'    <origin xyz="{_f(spec.origin_xyz)}" rpy="{_f(spec.origin_rpy)}"/>\n'
            f'    <axis xyz="{_f(spec.axis)}"/>\n'
            f'    <limit lower="{spec.lower:.9g}" upper="{spec.upper:.9g}" '
            f'effort="{spec.effort:.9g}" velocity="{spec.velocity:.9g}"/>\n'
            f'    <dynamics damping="0.0" friction="0.0"/>\n'
            f'  </joint>\n')


def jaco_urdf(name: str = "graspling_jaco", finger_friction: float = FINGER_FRICTION) -> str:
    """The URDF text of the JACO-style arm (see the module docstring for its sources)."""
    out = [f'<?xml version="1.0"?>\n<robot name="{name}">\n']
    link_names = list(ARM_LINKS)
    for index, link in enumerate(link_names):
        # the joint after link i is ARM_JOINTS[i]; its origin is written in link i
        next_origin = ARM_JOINTS[index].origin_xyz if index < len(ARM_JOINTS) else None
        out.append(_arm_link_xml(ARM_LINKS[link], next_origin))
    for joint in ARM_JOINTS:
        out.append(_joint_xml(joint))
    for i in range(3):
        out.append(_phalanx_xml(FINGER_JOINTS[i].child, PROXIMAL_SIZE, PROXIMAL_Y_RANGE, finger_friction))
        out.append(_phalanx_xml(FINGER_TIP_JOINTS[i].child, DISTAL_SIZE, DISTAL_Y_RANGE, finger_friction))
        out.append(_joint_xml(FINGER_JOINTS[i]))
        out.append(_joint_xml(FINGER_TIP_JOINTS[i]))
    for frame, xyz, rpy in (("end_effector", KINOVA_END_EFFECTOR_XYZ, KINOVA_END_EFFECTOR_RPY),
                            ("grasp_frame", (0.0, 0.0, -GRASP_DEPTH), GRASP_FRAME_RPY)):
        # a virtual frame still needs an inertial block, or pybullet gives it 1 kg
        out.append(f'  <link name="{frame}">' + _inertial(1e-5, (0, 0, 0), (1e-9, 1e-9, 1e-9))
                   + '  </link>\n'
                   f'  <joint name="joint_{frame}" type="fixed"><parent link="link_6"/>'
                   f'<child link="{frame}"/><origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/></joint>\n')
    out.append("</robot>\n")
    return "".join(out)


def jaco_urdf_path(cache_dir: str | Path | None = None,
                   finger_friction: float = FINGER_FRICTION) -> Path:
    """Write the URDF once into a cache folder and return its path.

    The default folder is ``robots/`` under the user cache directory
    (:func:`graspling.paths.cache_dir`). The file name carries a hash of the
    content, so a changed model never reuses a stale file."""
    text = jaco_urdf(finger_friction=finger_friction)
    digest = hashlib.sha1(text.encode()).hexdigest()[:12]
    folder = Path(cache_dir) if cache_dir is not None else user_cache_dir("robots")
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"jaco_j2n6s300_{digest}.urdf"
    if not path.exists():
        with tempfile.NamedTemporaryFile("w", dir=folder, suffix=".tmp", delete=False) as tmp:
            tmp.write(text)
        os.replace(tmp.name, path)   # atomic: parallel workers never read a half-written file
    return path


# --- Kinova's own description -------------------------------------------------------
def kinova_urdf_from_xacro(kinova_dir: str | Path, model: str = "j2n6s300",
                           out_dir: str | Path | None = None) -> Path:
    """Convert Kinova's xacro description of ``model`` to a URDF that pybullet loads.

    ``$(find kinova_description)`` and ``package://kinova_description`` are replaced
    by ``kinova_dir``; the meshes named ``.dae`` in the xacro are the ``.STL`` files
    shipped beside it; the Gazebo-only include (absent from the folder) is dropped.

    Raises
    ------
    ObjectLoadError
        When the folder lacks the xacro files or xacro cannot expand them.
    """
    import xacro  # optional dependency (the test extra)

    kinova_dir = Path(kinova_dir).resolve()
    source = kinova_dir / "urdf" / f"{model}_standalone.xacro"
    if not source.exists():
        raise ObjectLoadError(f"Kinova model {model!r}: no {source}")
    work = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="graspling_kinova_"))
    (work / "urdf").mkdir(parents=True, exist_ok=True)
    for xacro_file in (kinova_dir / "urdf").glob("*.xacro"):
        text = xacro_file.read_text()
        text = text.replace("$(find kinova_description)", str(work))
        text = re.sub(r'<xacro:include filename="[^"]*kinova\.gazebo"\s*/>', "", text)
        text = re.sub(r'<xacro:gazebo_config[^>]*/>', "", text)
        text = text.replace("package://kinova_description/meshes/", f"{kinova_dir / 'meshes'}/")
        text = text.replace('.dae"', '.STL"')
        (work / "urdf" / xacro_file.name).write_text(text)
    try:
        document = xacro.process_file(str(work / "urdf" / source.name))
    except Exception as exc:  # xacro raises its own and XML errors
        raise ObjectLoadError(f"Kinova model {model!r}: xacro failed: {exc}") from exc
    text = document.toprettyxml(indent="  ")
    if f"{model}_link_6" in text:
        # our grasp_frame, so that sim.arm.JacoArm can drive Kinova's model too
        frame = (f'  <link name="{model}_grasp_frame">'
                 + _inertial(1e-5, (0, 0, 0), (1e-9, 1e-9, 1e-9)) + '  </link>\n'
                 f'  <joint name="{model}_joint_grasp_frame" type="fixed"><parent link="{model}_link_6"/>'
                 f'<child link="{model}_grasp_frame"/><origin xyz="0 0 {-GRASP_DEPTH}" '
                 f'rpy="{_f(GRASP_FRAME_RPY)}"/></joint>\n')
        text = text.replace("</robot>", frame + "</robot>")
    out = work / f"{model}.urdf"
    out.write_text(text)
    return out
