"""Object tracking and key views (``C_track`` of Eqs. 1-2 of the Naive Bayes paper).

Each frame's objects are associated with the live tracks by their centroids: the
Hungarian algorithm (SciPy's ``linear_sum_assignment``) on the centroid distances,
with pairs farther apart than ``gate_distance`` forbidden. An unmatched object
starts a new track; a track unseen for more than ``max_missed`` frames ends. A view
is a key view, worth storing, only when its track is new or the object moved more
than ``key_view_translation`` or turned more than ``key_view_rotation_deg`` about
the table normal since the track's last key view: a static object does not pile up
redundant views.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Sequence

import numpy as np

from graspling.config import StageConfig, require_non_negative, require_positive
from graspling.errors import InvalidConfig, InvalidInput
from .types import ObjectCandidate

log = logging.getLogger(__name__)

_FORBIDDEN = 1e6


@dataclasses.dataclass(frozen=True)
class TrackingConfig(StageConfig):
    """Association gate and key-view thresholds (metres, degrees, frames)."""

    gate_distance: float = 0.1
    key_view_translation: float = 0.02
    key_view_rotation_deg: float = 10.0
    max_missed: int = 5

    def validate(self) -> None:
        require_positive("TrackingConfig", gate_distance=self.gate_distance)
        require_non_negative("TrackingConfig", key_view_translation=self.key_view_translation,
                             key_view_rotation_deg=self.key_view_rotation_deg)
        if not isinstance(self.max_missed, int) or self.max_missed < 0:
            raise InvalidConfig(f"TrackingConfig.max_missed must be a non-negative int, "
                                f"got {self.max_missed!r}")


@dataclasses.dataclass(frozen=True)
class TrackUpdate:
    """What the tracker decided for one object of a frame."""

    track_id: int
    is_key_view: bool
    is_new: bool
    moved: float          # metres since the track's last key view
    turned_deg: float     # degrees about the table normal since the last key view


@dataclasses.dataclass
class _Track:
    track_id: int
    centroid: np.ndarray
    key_centroid: np.ndarray
    key_axis: np.ndarray
    missed: int = 0


def _axis_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two main axes, which have no sign: in [0, 90] degrees."""
    cos = abs(float(np.dot(a, b)) / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-12))
    return float(np.degrees(np.arccos(min(1.0, cos))))


class ObjectTracker:
    """Keeps track ids across frames and applies the key-view rule.

    Examples
    --------
    >>> import numpy as np
    >>> tracker = ObjectTracker()
    >>> axis = np.array([1.0, 0, 0])
    >>> [u.track_id for u in tracker.update_centroids([[0, 0, 1.0], [0.3, 0, 1.0]], [axis, axis])]
    [0, 1]
    >>> ups = tracker.update_centroids([[0.31, 0, 1.0], [0.005, 0, 1.0]], [axis, axis])
    >>> [(u.track_id, u.is_key_view) for u in ups]
    [(1, False), (0, False)]
    """

    def __init__(self, config: TrackingConfig | None = None):
        self.config = config or TrackingConfig()
        self._tracks: list[_Track] = []
        self._next_id = 0

    @property
    def active_track_ids(self) -> list[int]:
        return [t.track_id for t in self._tracks]

    def reset(self) -> None:
        self._tracks = []
        self._next_id = 0

    def update_centroids(self, centroids: Sequence, axes: Sequence) -> list[TrackUpdate]:
        """Associate one frame's objects (centroids and main axes) with the tracks."""
        from scipy.optimize import linear_sum_assignment

        cents = np.asarray(centroids, dtype=np.float64).reshape(-1, 3)
        axes_arr = np.asarray(axes, dtype=np.float64).reshape(-1, 3)
        if len(cents) != len(axes_arr):
            raise InvalidInput(f"{len(cents)} centroids but {len(axes_arr)} axes")
        if not (np.all(np.isfinite(cents)) and np.all(np.isfinite(axes_arr))):
            raise InvalidInput("centroids and axes must be finite")
        cfg = self.config
        assigned = np.full(len(cents), -1)
        if self._tracks and len(cents):
            previous = np.array([t.centroid for t in self._tracks])
            dist = np.linalg.norm(cents[:, None, :] - previous[None, :, :], axis=2)
            cost = np.where(dist <= cfg.gate_distance, dist, _FORBIDDEN)
            rows, cols = linear_sum_assignment(cost)
            for r, c in zip(rows, cols):
                if cost[r, c] < _FORBIDDEN:
                    assigned[r] = c
        updates = []
        matched_tracks = set()
        for i, (centroid, axis) in enumerate(zip(cents, axes_arr)):
            if assigned[i] >= 0:
                track = self._tracks[assigned[i]]
                matched_tracks.add(assigned[i])
                moved = float(np.linalg.norm(centroid - track.key_centroid))
                turned = _axis_angle_deg(axis, track.key_axis)
                key = moved > cfg.key_view_translation or turned > cfg.key_view_rotation_deg
                track.centroid, track.missed = centroid, 0
                if key:
                    track.key_centroid, track.key_axis = centroid, axis
                updates.append(TrackUpdate(track.track_id, key, False, moved, turned))
            else:
                track = _Track(self._next_id, centroid, centroid, axis)
                self._next_id += 1
                self._tracks.append(track)
                matched_tracks.add(len(self._tracks) - 1)
                updates.append(TrackUpdate(track.track_id, True, True, 0.0, 0.0))
        survivors = []
        for j, track in enumerate(self._tracks):
            if j not in matched_tracks:
                track.missed += 1
            if track.missed <= cfg.max_missed:
                survivors.append(track)
        self._tracks = survivors
        return updates

    def update(self, candidates: Sequence[ObjectCandidate]) -> list[ObjectCandidate]:
        """Track one frame's candidates; returns them with ``track_id`` set, in order.
        The key-view decisions are in :attr:`last_updates`."""
        candidates = list(candidates)
        self.last_updates = self.update_centroids([c.centroid for c in candidates],
                                                  [c.main_axis for c in candidates])
        return [dataclasses.replace(c, track_id=u.track_id)
                for c, u in zip(candidates, self.last_updates)]
