"""Proof that nothing acknowledged is lost: SIGKILL a teaching process and reopen."""

from __future__ import annotations

import pytest

from graspling.memory import _crashcheck


@pytest.mark.slow
def test_twenty_kills_lose_no_acknowledged_event_and_leave_no_partial_one(tmp_path):
    report = _crashcheck.run(tmp_path / "store", kills=20, seed=20261213)
    assert report.failures == []
    assert report.kills == 20
    # every kill acknowledged at least one event, and the store holds each of them,
    # plus at most the one in flight per kill
    assert report.acknowledged >= 20
    assert report.acknowledged <= report.persisted <= report.acknowledged + report.in_flight_persisted
    assert report.persisted == report.acknowledged + report.in_flight_persisted


def test_verify_detects_a_lost_or_partial_event(tmp_path):
    # The checker itself must fail on a damaged store, or the kill test proves nothing.
    import numpy as np

    from graspling.memory import MemoryStore
    from graspling.memory import keys as K

    path = tmp_path / "store"
    with MemoryStore(path) as store:
        pm = store.perceptual
        counts = {}
        for i in range(6):
            cat = _crashcheck.event_category(i)
            h = _crashcheck.event_histogram(i)
            counts[cat] = counts.get(cat, np.zeros(90)) + h
            pm.teach_view(cat, h, f"e{i:07d}", {"event": i, "cloud": _crashcheck.event_cloud(i)},
                          model_update={"word_counts": counts[cat], "last_event": i},
                          track_id=i, correction=i % 3 == 0,
                          learner=(_crashcheck.LEARNER, {"events": i + 1,
                                                         "sum": sum(counts.values())}))
    assert _crashcheck.verify(path, acked_max=5, checked_upto=0) == (6, [])
    n, problems = _crashcheck.verify(path, acked_max=7, checked_upto=0)
    assert any("acknowledged event 7 is missing" in p for p in problems)
    with MemoryStore(path) as store:  # a view without its counter and model update
        store._db.delete(K.view_key(b"c1", b"e0000001"))
    n, problems = _crashcheck.verify(path, acked_max=4, checked_upto=0)
    assert n == -1 and any("points to the missing view" in p for p in problems)
    with MemoryStore(path) as store:
        store._db.delete(K.track_key(1, b"c1", b"e0000001"))
    n, problems = _crashcheck.verify(path, acked_max=4, checked_upto=0)
    assert n == 5 and any("not 0..4" in p for p in problems)
    assert any("counters" in p for p in problems)
    assert any("model != sum" in p for p in problems)
