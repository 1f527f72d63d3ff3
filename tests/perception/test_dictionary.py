"""The visual-word dictionary and the object view's histograms."""

import numpy as np
import pytest

from graspling.errors import DictionaryError, InvalidInput, NotFitted
from graspling.perception import describe_object, spin_image_pool, tabletop_scene, detect_objects
from graspling.perception.dictionary import VisualWordDictionary


@pytest.fixture(scope="module")
def pool():
    rng = np.random.default_rng(3)
    centres = rng.random((6, 45))
    return np.vstack([c + rng.normal(0, 0.01, (40, 45)) for c in centres])


def test_words_are_the_k_means_centres_and_histograms_count_nearest_words(pool):
    vocab = VisualWordDictionary(n_words=6, random_state=0).fit(pool)
    assert vocab.words_.shape == (6, 45)
    words = vocab.predict(pool)
    # every well-separated group maps to one word
    assert all(len(set(words[i * 40:(i + 1) * 40].tolist())) == 1 for i in range(6))
    h = vocab.transform(pool[:50])
    assert h.sum() == 50 and sorted(h[h > 0].tolist()) == [10.0, 40.0]


def test_same_seed_same_words(pool):
    a = VisualWordDictionary(n_words=8, random_state=5).fit(pool)
    b = VisualWordDictionary(n_words=8, random_state=5).fit(pool)
    np.testing.assert_array_equal(a.words_, b.words_)


def test_save_and_load_keep_words_and_parameters(tmp_path, pool):
    vocab = VisualWordDictionary(n_words=6, random_state=2, n_init=2).fit(pool)
    path = vocab.save(tmp_path / "vocab")
    assert path.suffix == ".npz"
    back = VisualWordDictionary.load(path)
    assert back.get_params() == vocab.get_params()
    np.testing.assert_array_equal(back.words_, vocab.words_)
    np.testing.assert_array_equal(back.transform(pool), vocab.transform(pool))


def test_misuse_raises_named_errors(tmp_path, pool):
    with pytest.raises(NotFitted):
        VisualWordDictionary().transform(pool)
    with pytest.raises(DictionaryError, match="fewer than n_words"):
        VisualWordDictionary(n_words=90).fit(pool[:50])
    vocab = VisualWordDictionary(n_words=4).fit(pool)
    with pytest.raises(DictionaryError, match="bins"):
        vocab.transform(np.zeros((3, 10)))
    with pytest.raises(InvalidInput):
        vocab.transform(np.full((2, 45), np.nan))
    (tmp_path / "broken.npz").write_bytes(b"not a zip")
    with pytest.raises(DictionaryError):
        VisualWordDictionary.load(tmp_path / "broken.npz")
    with pytest.raises(DictionaryError):
        VisualWordDictionary.load(tmp_path / "absent.npz")


def test_object_views_from_a_scene_have_word_and_colour_histograms():
    synthetic = tabletop_scene(seed=4, n_objects=3, image_size=(240, 180))
    scene = detect_objects(synthetic.cloud, up=synthetic.up)
    pool = spin_image_pool(scene.objects)
    vocab = VisualWordDictionary(n_words=90, random_state=0).fit(pool)
    views = [describe_object(obj, vocab) for obj in scene.objects]
    for view, obj in zip(views, scene.objects):
        assert view.histogram.shape == (90,)
        assert view.histogram.sum() == len(view.spin_images) == len(view.keypoints)
        assert view.candidate is obj
        assert view.color_histogram.sum() == pytest.approx(1.0)
    assert sum(len(v.spin_images) for v in views) == len(pool)
    # differently coloured objects have different dominant hue bins
    assert len({int(np.argmax(v.color_histogram)) for v in views}) == 3


def test_nearest_word_kernel_matches_numpy(pool):
    from graspling.perception._kernels import nearest_words
    from graspling.perception.dictionary import _nearest_words_numpy

    rng = np.random.default_rng(9)
    words = rng.random((17, 45))
    np.testing.assert_array_equal(nearest_words(pool, words), _nearest_words_numpy(pool, words))
