"""Synthetic object clouds of known size for the grasp planner's tests."""

from __future__ import annotations

import numpy as np


def _place(local: np.ndarray, xy=(0.5, 0.0), yaw=0.0, z0=0.0) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return local @ rotation.T + np.array([xy[0], xy[1], z0])


def box_surface(size, n=3000, xy=(0.5, 0.0), yaw=0.0, rng=None, bottom=False) -> np.ndarray:
    """Points on the faces of a box of ``size`` (x, y, z) standing on z = 0.

    The bottom face is left out (the table hides it) unless ``bottom``.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    sx, sy, sz = size
    faces = [(0, -1), (0, 1), (1, -1), (1, 1), (2, 1)] + ([(2, -1)] if bottom else [])
    areas = np.array([{0: sy * sz, 1: sx * sz, 2: sx * sy}[axis] for axis, _ in faces])
    counts = rng.multinomial(n, areas / areas.sum())
    half = np.array(size) / 2.0
    chunks = []
    for (axis, sign), count in zip(faces, counts):
        p = rng.uniform(-half, half, size=(count, 3))
        p[:, axis] = sign * half[axis]
        chunks.append(p)
    local = np.concatenate(chunks)
    local[:, 2] += half[2]
    return _place(local, xy, yaw)


def cylinder_surface(radius, height, n=3000, xy=(0.5, 0.0), rng=None, top=True) -> np.ndarray:
    """Points on the side (and top) of an upright cylinder standing on z = 0."""
    rng = np.random.default_rng(0) if rng is None else rng
    side_area = 2 * np.pi * radius * height
    top_area = np.pi * radius ** 2 if top else 0.0
    n_top = int(round(n * top_area / (side_area + top_area)))
    t = rng.uniform(0, 2 * np.pi, n - n_top)
    side = np.column_stack([radius * np.cos(t), radius * np.sin(t),
                            rng.uniform(0, height, n - n_top)])
    r = radius * np.sqrt(rng.uniform(0, 1, n_top))
    t = rng.uniform(0, 2 * np.pi, n_top)
    cap = np.column_stack([r * np.cos(t), r * np.sin(t), np.full(n_top, height)])
    return _place(np.concatenate([side, cap]), xy)


def plate_surface(radius, height, n=3000, xy=(0.5, 0.0), rng=None) -> np.ndarray:
    """A plate: a shallow disc of ``radius`` whose rim rises to ``height``."""
    rng = np.random.default_rng(0) if rng is None else rng
    r = radius * np.sqrt(rng.uniform(0, 1, n))
    t = rng.uniform(0, 2 * np.pi, n)
    # flat well in the inner 70 %, rim rising linearly to the full height
    z = np.where(r < 0.7 * radius, 0.2 * height,
                 0.2 * height + 0.8 * height * (r - 0.7 * radius) / (0.3 * radius))
    return _place(np.column_stack([r * np.cos(t), r * np.sin(t), z]), xy)
