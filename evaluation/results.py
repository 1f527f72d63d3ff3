"""What one run of the simulated teacher produces: the trace of its asks and its result.

Kept apart from :mod:`.teacher` (which makes them) and :mod:`.metrics` (which
summarises and plots them), so that neither imports the other.
"""

from __future__ import annotations

import dataclasses
from typing import Any

__all__ = ["AskTrace", "ExperimentResult"]


@dataclasses.dataclass
class AskTrace:
    """Every ask of a run, column by column (``iteration`` counts from 1)."""

    iteration: list[int] = dataclasses.field(default_factory=list)
    k: list[int] = dataclasses.field(default_factory=list)
    true: list[Any] = dataclasses.field(default_factory=list)
    predicted: list[Any] = dataclasses.field(default_factory=list)
    correct: list[bool] = dataclasses.field(default_factory=list)
    n_known: list[int] = dataclasses.field(default_factory=list)
    success: list[float] = dataclasses.field(default_factory=list)
    view: list[str] = dataclasses.field(default_factory=list)
    unknown: list[bool] = dataclasses.field(default_factory=list)  # the learner said Unknown

    def rows(self) -> list[dict[str, Any]]:
        names = [f.name for f in dataclasses.fields(self)]
        return [dict(zip(names, values)) for values in zip(*(getattr(self, n) for n in names))]

    def __len__(self) -> int:
        return len(self.iteration)


@dataclasses.dataclass
class ExperimentResult:
    """One run of the protocol: metrics, stop reason, introductions and the trace."""

    seed: int
    stop_reason: str
    metrics: dict[str, float]
    category_order: list[Any]
    introductions: list[dict[str, Any]]   # iteration (asks so far), category, n_known,
                                          # views stored so far, the taught views' keys
    crossings: list[dict[str, Any]]       # iteration, n_known, success
    trace: AskTrace

    def summary(self) -> dict[str, Any]:
        return {"seed": int(self.seed), **self.metrics, "stop_reason": self.stop_reason}
