"""A simulated tactile array on the hand's finger pads: one normal-force series per taxel.

The online MLDA paper's hand carries a tactile array of 162 elements and fits
every element's series by Eq. 1 (Sect. 3.2.3). Here each phalanx of the three
fingers (proximal and distal) carries a grid of taxels on its inner pad, the
``+y`` face of the phalanx box in its link frame (:mod:`graspling.sim.jaco_model`:
length along x from the joint, width along z). At every physics step the
array reads pybullet's contact points on those links (``getContactPoints``:
``normalForce``, ``positionOnA``), maps each point into the link frame and
shares its normal force between the four nearest taxel centres by bilinear
weights, so that a contact sliding across the pad moves its load smoothly from
one taxel to the next. Contacts on the back half of a phalanx (the outer
side) are not felt: the pad is on the inner side only.

With the defaults (3 taxels along x, 2 across, on 6 phalanges) a grasp gives
36 series. Softness enters through the object's contact stiffness and damping
(``ObjectSpec.contact_parameters``, set by ``changeDynamics``): a soft object
lets the pad sink in, so its load rises more slowly.

Examples
--------
>>> layout = TaxelLayout.default()
>>> layout.n_taxels, layout.names[0]
(36, 'finger 1 proximal x0 z0')
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pybullet as pb

from graspling.config import StageConfig, require_positive
from graspling.errors import InvalidConfig, SimulationError
from . import jaco_model


@dataclass(frozen=True)
class TactileConfig(StageConfig):
    """Taxel grid per phalanx pad and the force a taxel must feel to count as touched."""

    taxels_along: int = 3           # along the phalanx (x)
    taxels_across: int = 2          # across the pad (z)
    touch_threshold: float = 0.05   # N: a taxel whose peak stays below this was not touched
    hold_time: float = 0.5          # s of recording after the fingers stop (the hold)

    def validate(self) -> None:
        require_positive("TactileConfig", taxels_along=self.taxels_along,
                         taxels_across=self.taxels_across, touch_threshold=self.touch_threshold)
        if self.hold_time < 0:
            raise InvalidConfig(f"TactileConfig.hold_time must be >= 0, got {self.hold_time}")


@dataclass(frozen=True)
class TaxelLayout:
    """Where the taxels are: per taxel its finger (1-3), phalanx and centre on the pad.

    ``centres`` are ``(n, 2)`` (x along the phalanx, z across it) in metres in the
    phalanx's link frame; the pad face is at ``y = pad_y[phalanx]``.
    """

    finger: np.ndarray
    phalanx: tuple[str, ...]
    centres: np.ndarray
    grid: tuple[int, int]
    sizes: dict = field(default_factory=dict)

    @classmethod
    def default(cls, config: TactileConfig | None = None) -> "TaxelLayout":
        cfg = config or TactileConfig()
        nx, nz = cfg.taxels_along, cfg.taxels_across
        finger, phalanx, centres = [], [], []
        sizes = {"proximal": (jaco_model.PROXIMAL_SIZE, jaco_model.PROXIMAL_Y_RANGE),
                 "distal": (jaco_model.DISTAL_SIZE, jaco_model.DISTAL_Y_RANGE)}
        for f in range(3):
            for kind, (size, _) in sizes.items():
                length, width = size[0], size[2]
                for i in range(nx):
                    for j in range(nz):
                        finger.append(f + 1)
                        phalanx.append(kind)
                        centres.append(((i + 0.5) * length / nx, -width / 2 + (j + 0.5) * width / nz))
        return cls(np.asarray(finger), tuple(phalanx), np.asarray(centres, dtype=np.float64), (nx, nz),
                   sizes)

    @property
    def n_taxels(self) -> int:
        return int(self.finger.size)

    @property
    def names(self) -> list[str]:
        nx, nz = self.grid
        out = []
        for k in range(self.n_taxels):
            local = k % (nx * nz)
            out.append(f"finger {self.finger[k]} {self.phalanx[k]} x{local // nz} z{local % nz}")
        return out


def bilinear_weights(x: np.ndarray, z: np.ndarray, length: float, width: float,
                     nx: int, nz: int) -> tuple[np.ndarray, np.ndarray]:
    """Share points on a pad between its ``nx`` x ``nz`` taxel centres (bilinear).

    Returns ``(index, weight)``, each ``(n_points, 4)``: the taxel index within
    the pad (row-major, x then z) and the share of the point's force it gets.
    Points beyond the outer centres go wholly to the edge taxels.

    Examples
    --------
    A point at the middle of a 5 x 2 cm pad with 3 x 2 taxels lies on the middle
    row, halfway across: taxels 2 and 3 get half each.

    >>> idx, w = bilinear_weights(np.array([0.025]), np.array([0.0]), 0.05, 0.02, 3, 2)
    >>> {int(i): float(v) for i, v in zip(idx[0], w[0]) if v > 0}
    {2: 0.5, 3: 0.5}
    """
    fx = np.clip(np.asarray(x, float) / (length / nx) - 0.5, 0.0, nx - 1)
    fz = np.clip((np.asarray(z, float) + width / 2) / (width / nz) - 0.5, 0.0, nz - 1)
    ix0 = np.minimum(np.floor(fx).astype(int), max(nx - 2, 0))
    iz0 = np.minimum(np.floor(fz).astype(int), max(nz - 2, 0))
    ux = fx - ix0 if nx > 1 else np.zeros_like(fx)
    uz = fz - iz0 if nz > 1 else np.zeros_like(fz)
    ix1 = np.minimum(ix0 + 1, nx - 1)
    iz1 = np.minimum(iz0 + 1, nz - 1)
    index = np.stack([ix0 * nz + iz0, ix0 * nz + iz1, ix1 * nz + iz0, ix1 * nz + iz1], axis=1)
    weight = np.stack([(1 - ux) * (1 - uz), (1 - ux) * uz, ux * (1 - uz), ux * uz], axis=1)
    return index, weight


@dataclass
class TactileSeries:
    """The array's record of one grasp: ``forces[k, i]`` is taxel ``i``'s load (N) at ``times[k]``."""

    times: np.ndarray
    forces: np.ndarray
    layout: TaxelLayout

    def touched(self, threshold: float) -> np.ndarray:
        """Indices of the taxels whose peak load reached ``threshold`` newtons."""
        if self.forces.size == 0:
            return np.zeros(0, dtype=int)
        return np.flatnonzero(self.forces.max(axis=0) >= threshold)


class TactileArray:
    """The taxels of a :class:`graspling.sim.arm.JacoArm`'s hand, read from pybullet contacts.

    Parameters
    ----------
    arm : JacoArm
    config : TactileConfig, optional

    Use :meth:`read` for one reading, or :meth:`start` / :meth:`sample` /
    :meth:`stop` (or :meth:`wrap` a step function) to record a series.
    """

    def __init__(self, arm, config: TactileConfig | None = None) -> None:
        self.arm = arm
        self.client = arm.client
        self.body = arm.body
        self.config = config or TactileConfig()
        self.layout = TaxelLayout.default(self.config)
        nx, nz = self.config.taxels_along, self.config.taxels_across
        per_pad = nx * nz
        # pad links in layout order: finger 1 proximal, finger 1 distal, finger 2 ...
        self._pads: list[tuple[int, int, float, float, float]] = []
        for f in range(3):
            for kind, link in (("proximal", arm.finger_joints[f]), ("distal", arm.finger_tip_joints[f])):
                size, y_range = self.layout.sizes[kind]
                offset = len(self._pads) * per_pad
                # the pad is felt from the box's middle to its +y face
                self._pads.append((link, offset, size[0], size[2], 0.5 * (y_range[0] + y_range[1])))
        self._pad_of_link = {p[0]: k for k, p in enumerate(self._pads)}
        self._times: list[float] = []
        self._forces: list[np.ndarray] = []
        self._t0 = 0.0
        self._steps = 0
        self.recording = False

    def read(self, exclude_bodies=()) -> np.ndarray:
        """The load on every taxel now, ``(n_taxels,)`` newtons."""
        nx, nz = self.config.taxels_along, self.config.taxels_across
        out = np.zeros(self.layout.n_taxels)
        contacts = pb.getContactPoints(bodyA=self.body, physicsClientId=self.client)
        hits: dict[int, list] = {}
        for c in contacts:
            if c[2] == self.body or c[2] in exclude_bodies or c[9] <= 0.0:
                continue
            pad = self._pad_of_link.get(c[3])
            if pad is not None:
                hits.setdefault(pad, []).append((c[5], c[9]))
        if not hits:
            return out
        links = [self._pads[p][0] for p in hits]
        states = pb.getLinkStates(self.body, links, computeForwardKinematics=True,
                                  physicsClientId=self.client)
        for (pad, points), state in zip(hits.items(), states):
            _, offset, length, width, y_mid = self._pads[pad]
            origin = np.asarray(state[4])
            R = np.asarray(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            world = np.asarray([p[0] for p in points])
            force = np.asarray([p[1] for p in points])
            local = (world - origin) @ R            # R^T (p - o), row-wise
            inner = local[:, 1] >= y_mid
            if not inner.any():
                continue
            index, weight = bilinear_weights(local[inner, 0], local[inner, 2], length, width, nx, nz)
            np.add.at(out, offset + index.ravel(), (weight * force[inner, None]).ravel())
        return out

    # --- recording ------------------------------------------------------------------------
    def start(self) -> None:
        """Begin a new series (time 0 is the next step)."""
        self._times, self._forces, self._steps = [], [], 0
        self.recording = True

    def sample(self) -> None:
        """Record one reading; call after every physics step while recording."""
        if not self.recording:
            return
        self._steps += 1
        self._times.append(self._steps * self.arm.time_step)
        self._forces.append(self.read())

    def stop(self) -> TactileSeries:
        """End the series and return it."""
        self.recording = False
        if not self._times:
            raise SimulationError("the tactile array recorded no step (was the world stepped?)")
        return TactileSeries(np.asarray(self._times), np.vstack(self._forces), self.layout)

    def wrap(self, step: Callable[[], None]) -> Callable[[], None]:
        """A step function that steps the world and then samples the array."""
        def stepped() -> None:
            step()
            self.sample()
        return stepped

    def record_grasp(self, hand, step: Callable[[], None], hold_time: float | None = None):
        """Close ``hand`` (torque-stopped, constant velocity) and hold, recording the taxels.

        Returns ``(ClosingResult, TactileSeries)``; the series covers the closing
        and ``hold_time`` seconds of holding after it (default from the config).
        """
        hold = self.config.hold_time if hold_time is None else float(hold_time)
        wrapped = self.wrap(step)
        self.start()
        try:
            closing = hand.close(wrapped)
            for _ in range(int(round(hold / self.arm.time_step))):
                wrapped()
        finally:
            series = self.stop() if self._times else None
        return closing, series
