"""The colour of an object view: a normalised HSV histogram (OpenCV's colour
conversion and ``calcHist``), the visual channel next to shape in the multimodal
path."""

from __future__ import annotations

import numpy as np

from graspling.errors import EmptyCloud, InvalidInput


def color_histogram(colors, bins: int | tuple[int, int, int] = (8, 4, 4)) -> np.ndarray:
    """HSV histogram of RGB colours in [0, 1], flattened (H slowest) and summing to 1.

    Parameters
    ----------
    colors : (N, 3) array
        RGB in [0, 1] (values outside are clipped).
    bins : int or (h, s, v)
        Bins per channel (an int means the same for all three).

    Raises
    ------
    EmptyCloud
        No colour given.
    InvalidInput
        Wrong shape, non-finite values or bad ``bins``.

    Examples
    --------
    >>> import numpy as np
    >>> h = color_histogram(np.array([[1.0, 0, 0], [0.9, 0.05, 0.05]]), bins=4)
    >>> h.shape, float(h.sum()), int(np.argmax(h))
    ((64,), 1.0, 15)
    """
    import cv2

    array = np.asarray(colors)
    if array.dtype == object or not np.issubdtype(array.dtype, np.number):
        raise InvalidInput(f"colors must be numeric, got dtype {array.dtype}")
    if array.ndim != 2 or array.shape[1] != 3:
        raise InvalidInput(f"colors must have shape (N, 3), got {array.shape}")
    if len(array) == 0:
        raise EmptyCloud("no colours to histogram")
    if not np.all(np.isfinite(array)):
        raise InvalidInput("colors must be finite")
    nbins = (int(bins),) * 3 if np.isscalar(bins) else tuple(int(b) for b in bins)
    if len(nbins) != 3 or min(nbins) < 1:
        raise InvalidInput(f"bins must be a positive int or three of them, got {bins!r}")
    rgb = np.clip(array, 0.0, 1.0).astype(np.float32).reshape(-1, 1, 3)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)  # float input: H in [0, 360), S, V in [0, 1]
    # the upper edges are nudged so that S = 1 / V = 1 fall in the last bin
    hist = cv2.calcHist([hsv], [0, 1, 2], None, list(nbins), [0, 360, 0, 1.0001, 0, 1.0001])
    hist = hist.reshape(-1).astype(np.float64)
    return hist / hist.sum()


def rgb_to_lab(colors: np.ndarray) -> np.ndarray:
    """CIE L*a*b* (D65) of sRGB colours in [0, 1], by OpenCV's ``COLOR_RGB2Lab`` for
    float input: L in [0, 100], a and b about [-128, 127]. Euclidean distance in it
    is the colour difference Delta E (CIE76), about 2.3 for a just noticeable one.

    Parameters
    ----------
    colors : (N, 3) array
        RGB in [0, 1] (values outside are clipped); assumed finite.

    Examples
    --------
    >>> import numpy as np
    >>> rgb_to_lab(np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]])).round(1).tolist()
    [[100.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    >>> rgb_to_lab(np.array([[1.0, 0.0, 0.0]])).round(1).tolist()
    [[53.2, 80.1, 67.2]]
    """
    import cv2

    rgb = np.clip(np.asarray(colors, dtype=np.float32), 0.0, 1.0).reshape(-1, 1, 3)
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2Lab).reshape(-1, 3).astype(np.float64)
