"""A learner saved, the process restarted, the learner loaded: every answer as before."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest



def _views(rng, n_cats=6, n_per=12, n_words=90):
    profiles = rng.dirichlet(np.full(n_words, 0.3), size=n_cats)
    X = np.vstack([rng.multinomial(60, profiles[c], size=n_per) for c in range(n_cats)])
    y = np.repeat([f"cat_{c}" for c in range(n_cats)], n_per)
    order = rng.permutation(len(y))
    return X[order].astype(float), y[order]


@pytest.mark.slow
def test_naive_bayes_answers_identically_after_a_restart(tmp_path, rng):
    concepts = pytest.importorskip("concepts")
    from graspling.memory import MemoryStore

    X, y = _views(rng)
    X_test, _ = _views(np.random.default_rng(99))
    nb = concepts.IncrementalNaiveBayes(unknown_threshold=0.6)
    with MemoryStore(tmp_path / "m") as store:
        for start in range(0, len(y), 5):  # taught view by view, as the teacher does
            nb.partial_fit(X[start:start + 5], y[start:start + 5])
            for i in range(start, min(start + 5, len(y))):
                store.perceptual.teach_view(str(y[i]), X[i], f"v{i}")
        nb.save(store.perceptual)
    np.save(tmp_path / "X_test.npy", X_test)
    code = textwrap.dedent(f"""
        import numpy as np
        from graspling.concepts import IncrementalNaiveBayes
        from graspling.memory import MemoryStore
        with MemoryStore({str(tmp_path / "m")!r}) as store:
            nb = IncrementalNaiveBayes.load(store.perceptual)
        X = np.load({str(tmp_path / "X_test.npy")!r})
        np.save({str(tmp_path / "proba.npy")!r}, nb.predict_proba(X))
        np.save({str(tmp_path / "labels.npy")!r}, nb.predict(X).astype(str))
    """)
    subprocess.run([sys.executable, "-c", code], cwd=tmp_path, check=True, timeout=120)
    proba = np.load(tmp_path / "proba.npy")
    labels = np.load(tmp_path / "labels.npy")
    assert proba.tobytes() == nb.predict_proba(X_test).tobytes()  # bit for bit
    assert labels.tolist() == nb.predict(X_test).astype(str).tolist()
    assert len(set(labels.tolist())) > 2  # the check is on a learner that discriminates
