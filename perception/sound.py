"""Auditory features: MFCCs of the loud frames of a shake (Sect. 3.1 of the online MLDA paper).

The robot shakes an object and records the sound; frames quieter than a share
of the loudest are dropped as motor noise, and every kept frame is described
by 13 MFCCs (librosa). A k-means codebook of 50 words
(:class:`graspling.perception.dictionary.KMeansCodebook` with ``standardize=True``)
turns a shake's frames into the object's auditory histogram.
"""

from __future__ import annotations

import numpy as np

from graspling.errors import InvalidInput


def mfcc_frames(sound: np.ndarray, sample_rate: int = 16000, n_mfcc: int = 13,
                energy_ratio: float = 0.1) -> np.ndarray:
    """13 MFCCs of every frame louder than ``energy_ratio`` x the loudest (librosa).

    Quiet frames are dropped as motor noise (Sect. 3.1); a shake where nothing
    is louder keeps its loudest frames so the object still has a sound histogram.
    """
    import librosa

    y = np.asarray(sound, dtype=np.float32)
    if y.ndim == 1 and y.size >= 512 and not np.all(np.isfinite(y)):
        raise InvalidInput("sound contains NaN or infinite samples")
    if y.ndim != 1 or y.size < 512:
        raise InvalidInput(f"sound must be a 1-D signal of >= 512 samples, got shape {y.shape}")
    mfcc = librosa.feature.mfcc(y=y, sr=sample_rate, n_mfcc=n_mfcc, n_fft=512, hop_length=256)
    energy = librosa.feature.rms(y=y, frame_length=512, hop_length=256)[0][: mfcc.shape[1]]
    keep = energy >= energy_ratio * energy.max()
    return mfcc[:, keep].T
