"""Plain-Python references of the NPYLM lattice, for the tests of the compiled kernels.

They take the word bigram probability as a function ``prob(word, previous)``
(``previous`` ``None`` at the sentence start, ``word`` ``""`` for the sentence
end), so they check the lattice on its own: forward filtering without
scaling, the Viterbi path, and every segmentation of a short string.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

Prob = Callable[[str, "str | None"], float]


def forward_reference(text: str, L: int, prob: Prob) -> dict[tuple[int, int], float]:
    """alpha[t, k] = p(text[:t], last word text[t-k:t]), unscaled."""
    alpha: dict[tuple[int, int], float] = {}
    for t in range(1, len(text) + 1):
        for k in range(1, min(L, t) + 1):
            i = t - k
            word = text[i:t]
            if i == 0:
                alpha[t, k] = prob(word, None)
            else:
                alpha[t, k] = sum(alpha[i, j] * prob(word, text[i - j:i])
                                  for j in range(1, min(L, i) + 1))
    return alpha


def segmentations(text: str, L: int) -> Iterator[list[str]]:
    """Every segmentation of ``text`` into words of length 1 .. L."""
    if not text:
        yield []
        return
    for k in range(1, min(L, len(text)) + 1):
        for rest in segmentations(text[k:], L):
            yield [text[:k], *rest]


def segmentation_log_prob(words: list[str], prob: Prob) -> float:
    """log p(w_1 .. w_m, end) under the bigram model."""
    total, prev = 0.0, None
    for w in words:
        total += math.log(prob(w, prev))
        prev = w
    return total + math.log(prob("", prev))


def viterbi_reference(text: str, L: int, prob: Prob) -> tuple[list[str], float]:
    """The most probable segmentation by brute force over :func:`segmentations`."""
    best = max(segmentations(text, L), key=lambda ws: segmentation_log_prob(ws, prob))
    return best, segmentation_log_prob(best, prob)
