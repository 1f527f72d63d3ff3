"""Tracking by gated Hungarian association, and the key-view rule C_track."""

import numpy as np
import pytest

from graspling.errors import InvalidConfig, InvalidInput
from graspling.perception.tracking import ObjectTracker, TrackingConfig
from graspling.perception import detect_objects, tabletop_scene

X = np.array([1.0, 0, 0])
Y = np.array([0, 1.0, 0])


def test_ids_follow_objects_whatever_their_order():
    tracker = ObjectTracker()
    first = tracker.update_centroids([[0, 0, 1], [0.3, 0, 1], [0.6, 0, 1]], [X, X, X])
    assert [u.track_id for u in first] == [0, 1, 2] and all(u.is_new for u in first)
    second = tracker.update_centroids([[0.61, 0, 1], [0.0, 0.01, 1], [0.3, 0, 1]], [X, X, X])
    assert [u.track_id for u in second] == [2, 0, 1]
    assert not any(u.is_new for u in second)


def test_hungarian_beats_greedy_nearest_matching():
    tracker = ObjectTracker(TrackingConfig(gate_distance=0.2))
    tracker.update_centroids([[0, 0, 0], [0.1, 0, 0]], [X, X])
    # greedy nearest matching gives the object at 0.06 to track 1 (0.04 away) and the
    # one at 0.16 to track 0 (total 0.20); the assignment minimises the total (0.12)
    ups = tracker.update_centroids([[0.06, 0, 0], [0.16, 0, 0]], [X, X])
    assert [u.track_id for u in ups] == [0, 1]


def test_objects_beyond_the_gate_start_new_tracks_and_lost_tracks_expire():
    tracker = ObjectTracker(TrackingConfig(gate_distance=0.05, max_missed=1))
    tracker.update_centroids([[0, 0, 0]], [X])
    ups = tracker.update_centroids([[0.2, 0, 0]], [X])
    assert ups[0].track_id == 1 and ups[0].is_new
    assert tracker.active_track_ids == [0, 1]
    tracker.update_centroids([[0.2, 0, 0]], [X])
    assert tracker.active_track_ids == [1]  # track 0 missed twice > max_missed


def test_key_view_only_when_moved_or_turned_beyond_thresholds():
    tracker = ObjectTracker(TrackingConfig(key_view_translation=0.02, key_view_rotation_deg=10))
    assert tracker.update_centroids([[0, 0, 0]], [X])[0].is_key_view
    assert not tracker.update_centroids([[0.01, 0, 0]], [X])[0].is_key_view
    # small steps add up against the last key view
    assert tracker.update_centroids([[0.025, 0, 0]], [X])[0].is_key_view
    still = tracker.update_centroids([[0.025, 0, 0]], [-X])[0]
    assert not still.is_key_view and still.turned_deg == pytest.approx(0.0)  # axes have no sign
    turned = tracker.update_centroids([[0.025, 0, 0]], [np.cos(0.3) * X + np.sin(0.3) * Y])[0]
    assert turned.is_key_view and turned.turned_deg == pytest.approx(np.degrees(0.3))


def test_candidates_get_track_ids_across_frames():
    synthetic = tabletop_scene(seed=5, n_objects=3, image_size=(200, 150))
    scene = detect_objects(synthetic.cloud, up=synthetic.up)
    tracker = ObjectTracker()
    first = tracker.update(scene.objects)
    second = tracker.update(list(reversed(scene.objects)))
    assert [c.track_id for c in first] == [0, 1, 2]
    assert [c.track_id for c in second] == [2, 1, 0]
    assert not any(u.is_key_view for u in tracker.last_updates)


def test_bad_input_and_config():
    with pytest.raises(InvalidConfig):
        TrackingConfig(gate_distance=0)
    with pytest.raises(InvalidInput):
        ObjectTracker().update_centroids([[0, 0, 0]], [X, X])
    with pytest.raises(InvalidInput):
        ObjectTracker().update_centroids([[np.nan, 0, 0]], [X])


def test_pushing_one_object_gives_one_new_key_view_and_keeps_every_id():
    from graspling.perception.synthetic import moved

    first = tabletop_scene(seed=8, n_objects=3, image_size=(240, 180))
    pushed = list(first.objects)
    pushed[2] = moved(pushed[2], shift=(0.03, -0.02), turn=0.4)
    second = tabletop_scene(seed=9, image_size=(240, 180), objects=pushed)
    tracker = ObjectTracker()
    ids = {}
    for frame in (first, second):
        scene = detect_objects(frame.cloud, up=frame.up)
        tracked = tracker.update(scene.objects)
        for cand, update in zip(tracked, tracker.last_updates):
            label = np.bincount(frame.cloud.labels[cand.cloud.indices]).argmax()
            ids.setdefault(label, set()).add(update.track_id)
            if frame is second:
                assert update.is_key_view == (label == pushed[2].label)
    assert all(len(v) == 1 for v in ids.values()) and len(ids) == 3
