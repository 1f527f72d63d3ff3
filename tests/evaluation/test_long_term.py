"""The long-term loop (long-term paper Sect. II-E): curves, the lexicon's kinds of words, the command."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graspling.errors import InvalidConfig, InvalidInput
from graspling.evaluation.cli import main
from graspling.evaluation.long_term import LongTermConfig, _WordKinds, long_term_run

TINY = dict(n_objects=6, eval_every=3, n_particles=3, online_iter=5, transform_iter=5,
            sweeps_per_utterance=2)


def test_word_kinds_follow_the_voting_distance():
    kinds = _WordKinds({"kupu", "bokusu", "isu"}, {0: {"kupu"}}, threshold=0.5)
    assert kinds.kind("kupu") == "exact"
    assert kinds.kind("kopu") == "duplicate" and kinds.meaning("kopu") == "kupu"   # weight 0.75
    assert kinds.kind("zzzz") == "meaningless" and kinds.meaning("zzzz") is None


def test_a_short_run_records_consistent_curves():
    cfg = LongTermConfig(**TINY)
    res = long_term_run(cfg, seed=0)
    assert [r["step"] for r in res["curve"]] == [3, 6]
    sizes = [r["lexicon_size"] for r in res["curve"]]
    assert sizes == sorted(sizes) and sizes[-1] == res["lexicon"]["size"]          # it only grows
    lex = res["lexicon"]
    assert lex["exact"] + lex["duplicate"] + lex["meaningless"] == lex["size"]
    assert res["word_capacity"] >= lex["size"]
    assert not set(res["test_objects"]) & set(res["order"])                          # held out
    for r in res["curve"]:
        for v in ("voting", "exact"):
            assert 0 <= r[f"accuracy_{v}"] <= 1 and 0 <= r[f"histogram_meaningful_share_{v}"] <= 1
    # the same seed, the same run; a shorter run is the beginning of a longer one
    assert long_term_run(cfg, seed=0)["curve"] == res["curve"]
    shorter = long_term_run(cfg.replace(n_objects=3), seed=0)
    assert shorter["curve"] == res["curve"][:1] and shorter["order"] == res["order"][:3]


def test_config_refuses_bad_settings():
    with pytest.raises(InvalidConfig):
        LongTermConfig(pool_objects=12)
    with pytest.raises(InvalidConfig):
        LongTermConfig(voting_threshold=1.0)
    with pytest.raises(InvalidConfig):
        LongTermConfig(n_objects=0)


def test_a_lexicon_outgrowing_the_histograms_is_a_named_error():
    with pytest.raises(InvalidInput):
        long_term_run(LongTermConfig(**TINY, word_capacity=5), seed=0)


def test_the_command_writes_json_and_png(tmp_path):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text("[long_term]\n" + "\n".join(f"{k} = {v}" for k, v in TINY.items()))
    out = tmp_path / "out"
    assert main(["long-term", "--objects", "4", "--out", str(out), "--config", str(cfg)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["n_objects"] == 4 and summary["seed"] == 0
    assert [r["step"] for r in summary["results"]["curve"]] == [3, 4]
    assert (out / "long_term.png").stat().st_size > 0
    assert np.isfinite(summary["results"]["measured_error_rate"])
