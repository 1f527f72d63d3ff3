"""Haptic features: Eq. 1 of the online MLDA paper fitted to every taxel's series.

Each taxel's load during a grasp is approximated by

    p(t) = a atan(b (t + c)) + d                                  (Eq. 1)

(Sect. 3.2.3): ``a`` is the pressure level, ``b`` how fast the load rises
from the touch to the end of the finger motion (the hardness cue: a soft
object rises slowly, a small ``b``), ``c`` the moment of contact (it depends
on the object's size), ``d`` an offset proportional to ``a``. The pair
``(a, b)`` is the taxel's feature; a k-means codebook of 15 words
(:class:`graspling.perception.dictionary.KMeansCodebook`, standardised) turns a grasp's features
into a histogram.

A taxel the object never touched has nothing to fit: it gets the feature
``(0, 0)`` (no pressure, no rise), so that every grasp gives one feature per
taxel as on the paper's hand (162 per grasp there), and how many taxels an
object leaves untouched (its size and shape) still shows in the histogram.
``untouched="drop"`` leaves them out instead.
"""

from __future__ import annotations

import numpy as np

from graspling.errors import InvalidInput


def arctan_model(t, a, b, c, d):
    """p(t) = a atan(b (t + c)) + d (Eq. 1 of the online MLDA paper)."""
    return a * np.arctan(b * (t + c)) + d


def fit_arctan(times, values) -> np.ndarray:
    """Fit Eq. 1 to one sensor's time series; returns (a, b, c, d).

    Starting values from the series itself: a from half its rise over pi/2, c
    from the time it crosses half its range (the contact), b from the slope
    there; bounds keep a and b non-negative (a pressure that rises) and c within
    the recorded time, so the fit cannot wander to a flat line far away.

    Raises
    ------
    InvalidInput
        Fewer than 4 samples, mismatched lengths or non-finite values.

    Examples
    --------
    >>> t = np.linspace(0, 2, 200)
    >>> a, b, c, d = fit_arctan(t, 0.3 * np.arctan(8 * (t - 1.2)) + 0.5)
    >>> round(float(a), 2), round(float(b), 1), round(float(c), 2)
    (0.3, 8.0, -1.2)
    """
    from scipy.optimize import curve_fit

    t = np.asarray(times, dtype=np.float64)
    p = np.asarray(values, dtype=np.float64)
    if t.ndim != 1 or t.shape != p.shape or t.size < 4:
        raise InvalidInput(f"fit_arctan needs two equal 1-D series of >= 4 samples, got {t.shape}, {p.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
        raise InvalidInput("fit_arctan: the series contain NaN or infinite values")
    span = float(t[-1] - t[0]) or 1.0
    lo, hi = float(p.min()), float(p.max())
    rise = max(hi - lo, 1e-9)
    half = np.flatnonzero(p >= lo + 0.5 * rise)
    t_half = float(t[half[0]]) if half.size else float(t[t.size // 2])
    slope = float(np.max(np.abs(np.gradient(p, t)))) if np.ptp(t) > 0 else 1.0
    a0 = rise / np.pi
    b0 = max(slope / max(a0, 1e-9), 1.0 / span)
    p0 = [a0, b0, -t_half, lo + 0.5 * rise]
    bounds = ([0.0, 1e-3 / span, -float(t[-1]) - span, lo - rise],
              [10.0 * rise + 1e-6, 1e4 / span, -float(t[0]) + span, hi + rise])
    p0 = np.clip(p0, np.array(bounds[0]) + 1e-12, np.array(bounds[1]) - 1e-12)
    try:
        params, _ = curve_fit(arctan_model, t, p, p0=p0, bounds=bounds, maxfev=5000)
    except (RuntimeError, ValueError):
        params = p0  # no convergence: keep the data-driven start (still a fair summary)
    return np.asarray(params, dtype=np.float64)


def taxel_features(times, forces, touch_threshold: float = 0.05, untouched: str = "zero"):
    """Fit Eq. 1 to every taxel's series of one grasp.

    Parameters
    ----------
    times : (T,) seconds since the closing began
    forces : (T, n_taxels) newtons, one column per taxel
    touch_threshold : a taxel whose peak load stays below this (N) was not touched
    untouched : ``"zero"`` gives untouched taxels the feature (0, 0); ``"drop"``
        leaves them out

    Returns
    -------
    features : (n, 2) the (a, b) of each (kept) taxel; b at most 1 / time step
    params : (n, 4) the full (a, b, c, d), NaN for untouched taxels
    taxels : (n,) the index of each row's taxel

    Raises
    ------
    InvalidInput
        Shapes that do not match, NaN loads, or an unknown ``untouched``.

    Examples
    --------
    >>> t = np.linspace(0, 1.5, 200)
    >>> loads = np.column_stack([2.0 * np.arctan(12 * (t - 0.6)) + 3.0, np.zeros_like(t)])
    >>> features, params, taxels = taxel_features(t, loads)
    >>> np.round(features[0], 1).tolist(), features[1].tolist(), taxels.tolist()
    ([2.0, 12.0], [0.0, 0.0], [0, 1])
    """
    if untouched not in ("zero", "drop"):
        raise InvalidInput(f"taxel_features: untouched must be 'zero' or 'drop', got {untouched!r}")
    t = np.asarray(times, dtype=np.float64)
    f = np.asarray(forces, dtype=np.float64)
    if f.ndim != 2 or t.ndim != 1 or f.shape[0] != t.size:
        raise InvalidInput(f"taxel_features needs times (T,) and forces (T, n_taxels), got {t.shape}, {f.shape}")
    if not np.all(np.isfinite(f)):
        raise InvalidInput("taxel_features: the loads contain NaN or infinite values")
    # A rise within one sample cannot be told from a faster one: b is capped at
    # the sampling rate (1 / time step), so that step-like rises of hard objects
    # do not scatter over arbitrary large values the codebook would chase.
    max_rate = 1.0 / float(np.median(np.diff(t))) if t.size > 1 else np.inf
    features, params, taxels = [], [], []
    for i in range(f.shape[1]):
        if f[:, i].max() >= touch_threshold:
            p = fit_arctan(t, f[:, i])
            p[1] = min(p[1], max_rate)
            features.append(p[:2])
            params.append(p)
        elif untouched == "zero":
            features.append(np.zeros(2))
            params.append(np.full(4, np.nan))
        else:
            continue
        taxels.append(i)
    return (np.asarray(features, dtype=np.float64).reshape(-1, 2),
            np.asarray(params, dtype=np.float64).reshape(-1, 4), np.asarray(taxels, dtype=np.int64))
