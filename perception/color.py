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


# sRGB (D65) -> XYZ, IEC 61966-2-1
_RGB_TO_XYZ = np.array([[0.4124564, 0.3575761, 0.1804375],
                        [0.2126729, 0.7151522, 0.0721750],
                        [0.0193339, 0.1191920, 0.9503041]])
_WHITE_D65 = _RGB_TO_XYZ.sum(axis=1)  # the XYZ of RGB white, so that it maps to a = b = 0


def rgb_to_lab(colors: np.ndarray) -> np.ndarray:
    """CIE L*a*b* (D65) of sRGB colours in [0, 1], as OpenCV's ``COLOR_RGB2Lab`` for
    float input: L in [0, 100], a and b about [-128, 127]. Euclidean distance in it
    is the colour difference Delta E (CIE76), about 2.3 for a just noticeable one.

    Parameters
    ----------
    colors : (N, 3) array
        RGB in [0, 1] (values outside are clipped); assumed finite.

    Examples
    --------
    >>> import numpy as np
    >>> rgb_to_lab(np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]])).round(3).tolist()
    [[100.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    >>> rgb_to_lab(np.array([[1.0, 0.0, 0.0]])).round(1).tolist()
    [[53.2, 80.1, 67.2]]
    """
    rgb = np.clip(np.asarray(colors, dtype=np.float64), 0.0, 1.0)
    linear = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    xyz = (linear @ _RGB_TO_XYZ.T) / _WHITE_D65
    # the cube root with the linear segment near black (CIE 1976)
    f = np.where(xyz > (6.0 / 29.0) ** 3, np.cbrt(xyz), xyz / (3.0 * (6.0 / 29.0) ** 2) + 4.0 / 29.0)
    lab = np.empty_like(f)
    lab[:, 0] = 116.0 * f[:, 1] - 16.0
    lab[:, 1] = 500.0 * (f[:, 0] - f[:, 1])
    lab[:, 2] = 200.0 * (f[:, 1] - f[:, 2])
    return lab
