"""graspling words-eval end to end on a tiny configuration: JSON, PNGs, the split recorded."""

from __future__ import annotations

import json

import pytest

from graspling.evaluation.cli import main
from graspling.evaluation.words_eval import WordsEvalConfig
from graspling.errors import InvalidConfig

TINY = """
n_utterances = 40
error_rates = [0.0, 0.1]
sweeps = 4
curve_every = 2
n_objects = 11
utterances_per_object = 1
n_best = 2
conditions = [[1, 1], [2, 2]]
selection_sweeps = 2
mlda_iter = 5
mlda_trials = 1
transform_iter = 3
compare_scores = []
"""


@pytest.mark.slow
def test_words_eval_writes_results_and_plots(tmp_path):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    out = tmp_path / "out"
    assert main(["words-eval", "--out", str(out), "--config", str(cfg), "--seed", "0"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["split"] == "development" and summary["seed"] == 0
    res = summary["results"]
    assert [r["error_rate"] for r in res["segmentation"]] == [0.0, 0.1]
    for r in res["segmentation"]:
        assert 0.0 <= r["boundary_f"] <= 1.0
    assert [c["sweeps"] for c in res["segmentation"][1]["curve"]] == [2, 4]
    assert set(res["selection"]["conditions"]) == {"1,1", "2,2"}
    for c in res["selection"]["conditions"].values():
        assert c["levenshtein_mean"] >= 0 and c["distinct_words"] > 0 and 0 <= c["accuracy"] <= 1
        assert set(c["by_score"]) == {"base"} and c["score"] == "base"
        assert c["words_per_utterance"] > 0 and len(c["changes_per_round"]) <= 2
    assert (out / "segmentation.png").stat().st_size > 0 and (out / "selection.png").stat().st_size > 0


def test_config_refuses_bad_conditions():
    with pytest.raises(InvalidConfig):
        WordsEvalConfig(n_best=5, conditions=((10, 1),))
    with pytest.raises(InvalidConfig):
        WordsEvalConfig(error_rates=(1.2,))


def test_a_bad_config_file_is_a_named_error(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[words_eval]\nmax_word_length = 0\n")
    assert main(["words-eval", "--out", str(tmp_path / "o"), "--config", str(cfg)]) == 3
    assert "InvalidConfig" in capsys.readouterr().err
