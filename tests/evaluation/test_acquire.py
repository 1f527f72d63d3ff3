"""Senses for multimodal categorisation: Eq. 1 fits, codebooks, shake sound, MFCC, acquisition."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graspling.evaluation.cli import main
from graspling.evaluation.acquisition import select_specs, teacher_words
from graspling.errors import DictionaryError, InvalidInput
from graspling.perception.dictionary import KMeansCodebook
from graspling.perception.haptic import arctan_model, fit_arctan
from graspling.perception.sound import mfcc_frames


@pytest.mark.parametrize("a,b,c,d", [(0.3, 8.0, -1.2, 0.5), (2.0, 20.0, -0.6, 2.1), (0.05, 3.0, -1.0, 0.0)])
def test_arctan_fit_recovers_eq_1_parameters(a, b, c, d):
    t = np.linspace(0.0, 2.0, 240)
    rng = np.random.default_rng(0)
    p = arctan_model(t, a, b, c, d) + 0.002 * a * rng.standard_normal(t.size)
    fit = fit_arctan(t, p)
    np.testing.assert_allclose(fit, [a, b, c, d], rtol=0.08, atol=0.02)


def test_arctan_fit_of_a_harder_squeeze_has_a_steeper_b():
    t = np.linspace(0.0, 1.5, 300)
    ramp = lambda slope: np.clip((t - 0.8) * slope, 0.0, 0.45)   # torque rising to the stop
    soft, hard = fit_arctan(t, ramp(1.0)), fit_arctan(t, ramp(6.0))
    assert hard[1] > 2 * soft[1]


def test_arctan_fit_bad_input():
    with pytest.raises(InvalidInput, match=">= 4 samples"):
        fit_arctan([0, 1], [0, 1])
    with pytest.raises(InvalidInput, match="NaN"):
        fit_arctan([0, 1, 2, 3], [0, np.nan, 1, 1])


def test_codebook_histograms_count_every_feature():
    rng = np.random.default_rng(1)
    features = np.vstack([rng.normal(0, 0.1, (40, 2)), rng.normal(5, 0.1, (40, 2))])
    book = KMeansCodebook(2, random_state=0, standardize=True).fit(features)
    h1, h2 = book.transform(features[:40]), book.transform(features[40:])
    assert h1.sum() == 40 and h2.sum() == 40
    assert sorted(h1.tolist()) == [0.0, 40.0] and np.argmax(h1) != np.argmax(h2)
    with pytest.raises(DictionaryError, match="fewer than n_words=15"):
        KMeansCodebook(15).fit(features[:5])


def test_standardised_codebook_is_not_ruled_by_the_dimension_with_the_largest_unit():
    # two groups told apart by dimension 0 (small units); dimension 1 is large-unit noise
    rng = np.random.default_rng(2)
    groups = np.repeat([0, 1], 50)
    x = np.c_[groups * 1.0 + rng.normal(0, 0.05, 100), rng.normal(0, 100.0, 100)]
    plain = KMeansCodebook(2, random_state=0).fit(x).predict(x)
    scaled = KMeansCodebook(2, random_state=0, standardize=True).fit(x).predict(x)
    agreement = lambda p: max(np.mean(p == groups), np.mean(p != groups))
    assert agreement(scaled) == 1.0 and agreement(plain) < 0.8


def test_codebook_save_load_round_trip(tmp_path):
    x = np.random.default_rng(3).normal(size=(40, 3)) * [1.0, 10.0, 100.0]
    book = KMeansCodebook(4, random_state=1, standardize=True).fit(x)
    back = KMeansCodebook.load(book.save(tmp_path / "audio"))
    np.testing.assert_array_equal(back.transform(x), book.transform(x))
    np.testing.assert_array_equal(back.mean_, book.mean_)


def _bursts(seed: int = 0) -> np.ndarray:
    """Quiet noise with five loud decaying tone bursts: a shake of a container with contents."""
    rng = np.random.default_rng(seed)
    sr = 16000
    y = 0.002 * rng.standard_normal(3 * sr)
    ring = np.arange(int(0.05 * sr)) / sr
    for start in (0.3, 0.9, 1.5, 2.1, 2.7):
        i = int(start * sr)
        y[i:i + ring.size] += 0.5 * np.exp(-ring / 0.01) * np.sin(2 * np.pi * 5200 * ring)
    return y


def test_mfcc_frames_drop_quiet_frames():
    sound = _bursts()
    frames = mfcc_frames(sound)
    all_frames = mfcc_frames(sound, energy_ratio=0.0)
    assert frames.shape[1] == 13 and 0 < frames.shape[0] < all_frames.shape[0] / 4
    with pytest.raises(InvalidInput, match="512 samples"):
        mfcc_frames(np.zeros(100))
    with pytest.raises(InvalidInput, match="NaN"):
        mfcc_frames(np.r_[sound[:1000], np.nan])


class _Spec:
    def __init__(self, category, color, softness, rattle):
        self.category, self.color, self.softness, self.rattle = category, color, softness, rattle


def test_teacher_describes_name_colour_hardness_and_sound():
    words = teacher_words(_Spec("ball", (0.85, 0.1, 0.1, 1.0), 0.7, None), np.random.default_rng(0))
    assert words[:2] == ("ball", "ball") and {"red", "soft", "quiet"} <= set(words)
    words = teacher_words(_Spec("can", None, 0.0, "beans"), np.random.default_rng(0))
    assert {"hard", "sound"} <= set(words)


def test_object_selection_spreads_over_categories(monkeypatch):
    from graspling.sim.objects import builtin_library

    library = builtin_library()
    chosen = select_specs(library, "4")
    assert len({s.category for s in chosen}) == 4
    assert [s.name for s in select_specs(library, "mug_1,ball_1")] == ["mug_1", "ball_1"]
    with pytest.raises(InvalidInput, match="unknown object"):
        select_specs(library, "unicorn_1")


@pytest.mark.slow
def test_acquire_command_in_simulation(tmp_path):
    config = tmp_path / "quick.toml"
    config.write_text("n_views = 1\nn_grasps = 2\nshake_cycles = 2\nvisual_words = 10\n"
                      "haptic_words = 4\naudio_words = 8\n")
    out = tmp_path / "acq"
    assert main(["acquire", "--objects", "bottle_1,ball_1", "--config", str(config), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_objects"] == 2
    assert summary["acquired"] == {"visual": 2, "haptic": 2, "audio": 2, "words": 2}
    data = np.load(out / "histograms.npz")
    # one (a, b) feature per taxel (36 on the hand) and grasp
    assert data["haptic"].shape == (2, 4) and data["haptic"].sum(axis=1).tolist() == [72.0, 72.0]
    assert data["audio"].shape == (2, 8) and np.all(data["audio"].sum(axis=1) > 0)
    objects = json.loads((out / "objects.json").read_text())
    assert objects[0]["rattle"] == "liquid" and objects[0]["failures"] == []
    assert objects[0]["beads"] > 0 and objects[1]["beads"] == 0
    assert objects[0]["taxels_touched"] > 0 and objects[1]["taxels_touched"] > 0
    # the bottle's beads knock on its walls; the empty ball makes only the grip's
    # squeeze changes and motor noise
    assert objects[0]["contents_impact_energy"] > 0 and objects[1]["contents_impact_energy"] == 0
    assert objects[0]["sound_rms"] > 5 * objects[1]["sound_rms"]
    raw = np.load(out / "raw" / "bottle_1.npz")
    assert raw["grasp0_taxel_loads"].shape[1] == 36 and raw["sound"].size > 16000
    assert (raw["impact_kinds"] == 0).sum() > 50
    for name in summary["figures"]:
        assert (out / name).stat().st_size > 10_000
