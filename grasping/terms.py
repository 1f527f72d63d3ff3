"""Grasp terms: a grasp as one symbol of a small vocabulary, in the object's frame.

LM-LDA (:class:`graspling.concepts.LMLDA`) learns which grasps go with which
appearance from bags of *grasp terms*. A term is the grasp quantised in the
object frame of Sect. 7 (z up, x along the main horizontal axis, origin at the
bounding-box centre), so that the same kind of grasp on two objects of a kind
is the same term wherever they stand:

* the strategy (top, vertical side, horizontal side);
* the approach: the axis of the object frame the hand comes along (-z from
  above, +-x along the main axis, +-y across it);
* where the hand holds: the grasp point's position along x and along z as a
  share of the box (low / middle / high thirds);
* the width between the fingers, in bins up to the hand's opening.

``encode`` maps a grasp to its term index, ``decode`` a term back to what it
means, ``GraspTerms.score`` gives a planner's candidates the probability a model
gives their terms, and ``GraspTerms.rank`` re-orders a plan by it.

>>> import numpy as np
>>> from graspling.grasping.types import Grasp, GraspStrategy, ObjectFrame
>>> frame = ObjectFrame(T_world_object=np.eye(4), extent=np.array([0.1, 0.06, 0.2]))
>>> g = Grasp(GraspStrategy.TOP, np.array([0.0, 0.0, 0.09]), np.array([0, 0, 0, 1.0]), 0.06,
...           np.array([0.0, 0.0, 0.2]), np.array([0, 0, 0, 1.0]), object_frame=frame)
>>> vocabulary = GraspTerms(max_width=0.12)
>>> vocabulary.decode(vocabulary.encode(g))
{'strategy': 'top', 'approach': '-z', 'along_x': 'middle', 'height': 'high', 'width_bin': 1}
"""

from __future__ import annotations

import dataclasses
from typing import Iterable, Sequence

import numpy as np

from graspling.config import require_non_negative
from graspling.errors import InvalidConfig, InvalidInput, UnknownTerm

from .types import Grasp, GraspPlan, GraspStrategy, ObjectFrame

__all__ = ["GraspTerms"]

_STRATEGIES = tuple(s.value for s in GraspStrategy)
_APPROACHES = ("-z", "+x", "-x", "+y", "-y")
_THIRDS = ("low", "middle", "high")


def overrules(scores: np.ndarray, margin: float) -> np.ndarray:
    """Which of the scores of a planner's ranked grasps (``scores[0]`` its first) are
    more than ``margin`` above the first's: the grasps a learned choice may put ahead
    of the planner's own (:meth:`GraspTerms.rank`,
    :func:`graspling.evaluation.lmlda_eval.choose`). A negative or non-finite margin
    is an :class:`InvalidConfig`."""
    require_non_negative("overrules", margin=margin)
    scores = np.asarray(scores, dtype=np.float64)
    return scores > scores[0] + margin


@dataclasses.dataclass(frozen=True)
class GraspTerms:
    """The vocabulary of grasp terms (its size is ``n_terms``).

    Parameters
    ----------
    max_width : float
        The hand's widest opening (m); widths are binned over [0, max_width], and a
        wider grasp (an embrace, the centroid grasp of a wide bowl) falls in the last bin.
    width_bins : int
        Number of width bins.
    """

    max_width: float = 0.12
    width_bins: int = 3

    def __post_init__(self) -> None:
        if not (isinstance(self.max_width, (int, float)) and np.isfinite(self.max_width)
                and self.max_width > 0):
            raise InvalidConfig(f"GraspTerms: max_width must be positive, got {self.max_width!r}")
        if isinstance(self.width_bins, bool) or not isinstance(self.width_bins, int) \
                or self.width_bins < 1:
            raise InvalidConfig(f"GraspTerms: width_bins must be an integer >= 1, "
                                f"got {self.width_bins!r}")

    @property
    def shape(self) -> tuple[int, int, int, int, int]:
        return (len(_STRATEGIES), len(_APPROACHES), len(_THIRDS), len(_THIRDS), self.width_bins)

    @property
    def n_terms(self) -> int:
        return int(np.prod(self.shape))

    def encode(self, grasp: Grasp, frame: ObjectFrame | None = None) -> int:
        """The term of ``grasp`` in ``frame`` (default: the grasp's own object frame)."""
        frame = frame if frame is not None else grasp.object_frame
        if frame is None:
            raise InvalidInput("a grasp term needs the object frame the grasp was planned in")
        position = np.asarray(grasp.position, dtype=np.float64)
        approach = np.asarray(grasp.approach, dtype=np.float64)
        if not (np.isfinite(position).all() and np.isfinite(approach).all()
                and np.linalg.norm(approach) > 0 and np.isfinite(grasp.width)):
            raise InvalidInput("grasp with a non-finite position, approach or width")
        R, origin = frame.rotation, frame.origin
        local = R.T @ (position - origin)
        direction = R.T @ (approach / np.linalg.norm(approach))
        axis = int(np.argmax(np.abs(direction)))
        if axis == 2:
            approach_index = 0
        else:
            approach_index = 1 + 2 * axis + (0 if direction[axis] > 0 else 1)
        extent = np.maximum(np.asarray(frame.extent, dtype=np.float64), 1e-6)
        share = np.clip(local / extent + 0.5, 0.0, 1.0 - 1e-9)   # 0 .. 1 across the box
        along_x, height = int(share[0] * 3), int(share[2] * 3)
        width = int(np.clip(grasp.width / self.max_width, 0.0, 1.0 - 1e-9) * self.width_bins)
        strategy = _STRATEGIES.index(GraspStrategy(grasp.strategy).value)
        return int(np.ravel_multi_index((strategy, approach_index, along_x, height, width),
                                        self.shape))

    def decode(self, term: int) -> dict:
        """What a term means: strategy, approach axis, where along x and how high, width bin."""
        if isinstance(term, bool) or not isinstance(term, (int, np.integer)) \
                or not 0 <= term < self.n_terms:
            raise UnknownTerm(f"grasp term {term!r} is not in the vocabulary 0..{self.n_terms - 1}")
        s, a, x, z, w = np.unravel_index(int(term), self.shape)
        return {"strategy": _STRATEGIES[s], "approach": _APPROACHES[a], "along_x": _THIRDS[x],
                "height": _THIRDS[z], "width_bin": int(w)}

    def histogram(self, grasps: Iterable[Grasp], weights: Sequence[float] | None = None
                  ) -> np.ndarray:
        """A bag of terms: the (weighted) count of each term over ``grasps``."""
        grasps = list(grasps)
        counts = np.zeros(self.n_terms)
        w = np.ones(len(grasps)) if weights is None else np.asarray(weights, dtype=np.float64)
        if w.shape != (len(grasps),) or not np.isfinite(w).all() or (w < 0).any():
            raise InvalidInput("one finite, non-negative weight per grasp is needed")
        for grasp, weight in zip(grasps, w):
            counts[self.encode(grasp)] += weight
        return counts

    def score(self, grasps: Sequence[Grasp], term_proba: np.ndarray) -> np.ndarray:
        """P(term of each grasp) under a term distribution (one row of ``predict_terms``)."""
        proba = np.asarray(term_proba, dtype=np.float64)
        if proba.shape != (self.n_terms,):
            raise UnknownTerm(f"term distribution of shape {proba.shape}, expected "
                               f"({self.n_terms},)")
        return np.array([proba[self.encode(g)] for g in grasps])

    def rank(self, plan: GraspPlan, scores: np.ndarray, margin: float | None = None) -> GraspPlan:
        """The plan with its grasps re-ordered by the score of their terms, best first
        (equal scores keep the planner's order): a model's choice among the grasps the
        planner has already checked for the hand and the table.

        ``scores`` holds one value per term, e.g. a row of
        :meth:`graspling.concepts.LMLDA.predict_terms` for the object's view (or
        :func:`graspling.evaluation.lmlda_eval.success_scores` of it). With a
        ``margin``, only the grasps whose score exceeds the planner's first grasp's by
        more than ``margin`` move ahead of it (best first); the others keep the
        planner's order: the model overrules the planner only where it is clearly
        more confident. (A margin of 0 is not None: the grasps behind the first keep
        the planner's order instead of being sorted by score.) Scores of the wrong
        shape are an :class:`UnknownTerm`, non-finite scores an :class:`InvalidInput`,
        a negative or non-finite margin an :class:`InvalidConfig`.

        >>> import numpy as np
        >>> from graspling.grasping import GraspConfig, plan_grasps
        >>> from graspling.perception.synthetic import box_surface
        >>> plan = plan_grasps(box_surface((0.06, 0.05, 0.12), n=2000), config=GraspConfig.for_jaco())
        >>> vocabulary = GraspTerms()
        >>> liked = np.zeros(vocabulary.n_terms)
        >>> liked[vocabulary.encode(plan.grasps[-1])] = 1.0
        >>> vocabulary.encode(vocabulary.rank(plan, liked).grasps[0]) == vocabulary.encode(plan.grasps[-1])
        True
        """
        values = np.asarray(scores, dtype=np.float64)
        if values.shape != (self.n_terms,):
            raise UnknownTerm(f"term scores of shape {values.shape}, expected ({self.n_terms},)")
        if not np.isfinite(values).all():
            raise InvalidInput("term scores must be finite")
        if not plan.grasps:
            return plan
        frame = plan.object_frame
        per_grasp = np.array([values[self.encode(g, frame if g.object_frame is None else None)]
                              for g in plan.grasps])
        if margin is not None:
            # the confident ones by score, then the planner's order (the first among them)
            per_grasp = np.where(overrules(per_grasp, margin), per_grasp, -np.inf)
        order = np.argsort(-per_grasp, kind="stable")
        return dataclasses.replace(plan, grasps=tuple(plan.grasps[i] for i in order))
