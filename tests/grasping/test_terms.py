"""Grasp terms: the grasp in its object's frame, one symbol, whatever the pose."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from graspling.errors import InvalidConfig, InvalidInput, UnknownTerm
from graspling.grasping.terms import GraspTerms
from graspling.grasping.types import Grasp, GraspStrategy, ObjectFrame

QUAT = np.array([0.0, 0.0, 0.0, 1.0])


def grasp(strategy, local, approach, width, frame):
    R, o = frame.rotation, frame.origin
    return Grasp(GraspStrategy(strategy), o + R @ np.asarray(local), QUAT, width,
                 o + R @ np.asarray(local), QUAT, object_frame=frame,
                 approach=R @ np.asarray(approach, dtype=float))


def frame_at(T):
    return ObjectFrame(T_world_object=T, extent=np.array([0.12, 0.06, 0.20]))


@settings(max_examples=60, deadline=None)
@given(strategy=st.sampled_from([s.value for s in GraspStrategy]),
       fx=st.floats(-0.49, 0.49), fz=st.floats(-0.49, 0.49),
       axis=st.sampled_from([(0, 0, -1), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)]),
       width=st.floats(0.0, 0.2), rotvec=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       shift=st.lists(st.floats(-1, 1), min_size=3, max_size=3))
def test_a_term_does_not_depend_on_where_the_object_stands(strategy, fx, fz, axis, width,
                                                          rotvec, shift):
    terms = GraspTerms(max_width=0.12)
    local = np.array([fx * 0.12, 0.0, fz * 0.20])
    here = grasp(strategy, local, axis, width, frame_at(np.eye(4)))
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = shift
    there = grasp(strategy, local, axis, width, frame_at(T))
    term = terms.encode(here)
    assert 0 <= term < terms.n_terms
    assert terms.encode(there) == term
    meaning = terms.decode(term)
    assert meaning["strategy"] == strategy
    assert meaning["approach"] == {(0, 0, -1): "-z", (1, 0, 0): "+x", (-1, 0, 0): "-x",
                                   (0, 1, 0): "+y", (0, -1, 0): "-y"}[axis]
    assert meaning["along_x"] == ("low", "middle", "high")[int((fx + 0.5) * 3)]
    assert meaning["height"] == ("low", "middle", "high")[int((fz + 0.5) * 3)]


def test_histogram_and_scores():
    terms = GraspTerms(max_width=0.12, width_bins=2)
    frame = frame_at(np.eye(4))
    top = grasp("top", [0, 0, 0.09], (0, 0, -1), 0.05, frame)
    side = grasp("horizontal_side", [0, 0, 0.0], (0, 1, 0), 0.10, frame)
    h = terms.histogram([top, top, side], weights=[1.0, 0.5, 2.0])
    assert h.sum() == 3.5 and h[terms.encode(top)] == 1.5 and h[terms.encode(side)] == 2.0
    proba = np.zeros(terms.n_terms)
    proba[terms.encode(side)] = 1.0
    assert terms.score([top, side], proba).tolist() == [0.0, 1.0]


def test_bad_input_is_named():
    terms = GraspTerms()
    frame = frame_at(np.eye(4))
    with pytest.raises(InvalidConfig):
        GraspTerms(max_width=0.0)
    with pytest.raises(InvalidConfig):
        GraspTerms(width_bins=True)
    with pytest.raises(InvalidInput, match="object frame"):
        terms.encode(Grasp(GraspStrategy.TOP, np.zeros(3), QUAT, 0.05, np.zeros(3), QUAT))
    with pytest.raises(InvalidInput, match="non-finite"):
        terms.encode(grasp("top", [np.nan, 0, 0], (0, 0, -1), 0.05, frame))
    with pytest.raises(UnknownTerm, match="not in the vocabulary"):
        terms.decode(terms.n_terms)
    with pytest.raises(UnknownTerm, match="not in the vocabulary"):
        terms.decode(-1)
    with pytest.raises(UnknownTerm, match="term distribution"):
        terms.score([], np.ones(3))
    with pytest.raises(InvalidInput, match="weight"):
        terms.histogram([grasp("top", [0, 0, 0], (0, 0, -1), 0.05, frame)], weights=[-1.0])


def test_docstring_example():
    import doctest

    from graspling.grasping import terms as module

    result = doctest.testmod(module)
    assert result.attempted > 0 and result.failed == 0


def test_rank_orders_a_plan_by_its_grasps_terms_and_keeps_the_planners_order_on_ties():
    from graspling.grasping import GraspConfig, GraspPlan, plan_grasps
    from graspling.perception.synthetic import box_surface

    plan = plan_grasps(box_surface((0.06, 0.05, 0.12), n=3000, rng=np.random.default_rng(2)),
                       config=GraspConfig.for_jaco())
    vocabulary = GraspTerms()
    terms = [vocabulary.encode(g) for g in plan.grasps]
    assert len(set(terms)) >= 2
    # equal scores everywhere: the planner's order
    assert vocabulary.rank(plan, np.ones(vocabulary.n_terms)).grasps == plan.grasps
    # the last grasp's term preferred: every grasp of that term first, in planner order
    liked = np.zeros(vocabulary.n_terms)
    liked[terms[-1]] = 1.0
    ranked = vocabulary.rank(plan, liked)
    favoured = [g for g, t in zip(plan.grasps, terms) if t == terms[-1]]
    assert list(ranked.grasps[:len(favoured)]) == favoured
    assert sorted(map(id, ranked.grasps)) == sorted(map(id, plan.grasps))
    assert ranked.object_frame is plan.object_frame and ranked.reason == plan.reason
    with pytest.raises(UnknownTerm):
        vocabulary.rank(plan, np.ones(vocabulary.n_terms + 1))
    with pytest.raises(InvalidInput):
        vocabulary.rank(plan, np.full(vocabulary.n_terms, np.nan))
    empty = GraspPlan((), plan.object_frame, None, "nothing")
    assert vocabulary.rank(empty, liked) is empty
    # with a margin, only the terms scoring more than that above the first grasp's
    # move ahead of it, best first; the rest keep the planner's order
    distinct = list(dict.fromkeys(terms))
    assert len(distinct) >= 3, "the box's plan needs three terms for this check"
    first, low, high = distinct[0], distinct[1], distinct[2]
    graded = np.zeros(vocabulary.n_terms)
    graded[[first, low, high]] = [0.2, 0.5, 0.9]
    by_term = {t: [g for g, u in zip(plan.grasps, terms) if u == t] for t in distinct}
    ahead = vocabulary.rank(plan, graded, margin=0.4).grasps
    assert list(ahead[:len(by_term[high])]) == by_term[high]            # 0.7 above: ahead
    assert list(ahead[len(by_term[high]):]) == [g for g in plan.grasps if g not in by_term[high]]
    assert vocabulary.rank(plan, graded, margin=0.75).grasps == plan.grasps
    # margin 0 moves both ahead, by score, and keeps the rest in the planner's order
    # (the first's term, then the unscored ones, as they come); None sorts them all
    both = by_term[high] + by_term[low]
    zero = vocabulary.rank(plan, graded, margin=0.0).grasps
    assert list(zero) == both + [g for g in plan.grasps if g not in both]
    assert list(vocabulary.rank(plan, graded).grasps) == both + by_term[first] + [
        g for g, t in zip(plan.grasps, terms) if t not in (first, low, high)]
    for bad in (-0.1, float("inf"), True):
        with pytest.raises(InvalidInput, match="margin"):
            vocabulary.rank(plan, graded, margin=bad)
