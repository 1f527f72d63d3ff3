"""The simulated teacher follows the protocol of ARCHITECTURE.md to the letter."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.base import BaseEstimator, ClassifierMixin

from graspling.concepts import HistogramError, IncrementalNaiveBayes, InstanceBasedLearner, LabelError
from graspling.evaluation.datasets import synthetic_views
from graspling.evaluation.features import ViewFeatures
from graspling.evaluation.metrics import accuracy_by_categories, summarise
from graspling.evaluation.teacher import SimulatedTeacher, TeacherConfig, run_experiments, run_teacher
from graspling.errors import DatasetError, InvalidConfig


class ConstantAnswer(ClassifierMixin, BaseEstimator):
    """A learner that always answers the same (to drive the protocol's branches)."""

    def __init__(self, answer="Unknown"):
        self.answer = answer

    def partial_fit(self, X, y):
        self.taught_ = getattr(self, "taught_", 0) + len(X)
        return self

    def predict(self, X):
        return np.array([self.answer] * len(X), dtype=object)


def views(n_categories=6, views_per_instance=12, seed=0, **kw):
    return synthetic_views(n_categories=n_categories, instances_per_category=2,
                           views_per_instance=views_per_instance, seed=seed, **kw)


def test_all_learned_run_obeys_every_rule_of_the_protocol():
    data = views(n_categories=8, concentration=1.0, instance_spread=0.5)
    result = run_teacher(data, IncrementalNaiveBayes(), seed=11)
    trace = result.trace
    assert result.stop_reason == "all_learned"
    assert result.metrics["TLC"] == 8 and result.metrics["learned"] == 8
    # step 1: every category once, in a seeded order; teaching uses three views
    assert sorted(result.category_order) == sorted(np.unique(data.categories))
    assert [i["category"] for i in result.introductions] == result.category_order
    assert all(len(i["views"]) == 3 for i in result.introductions)
    # no view is used twice, for teaching or asking
    used = [v for i in result.introductions for v in i["views"]] + trace.view
    assert len(used) == len(set(used))
    # asked views belong to the category asked
    key_category = dict(zip(data.keys, data.categories))
    assert all(key_category[v] == t for v, t in zip(trace.view, trace.true))
    # round robin c = k mod n over the known categories, in introduction order
    order = result.category_order
    for k, n, true in zip(trace.k, trace.n_known, trace.true):
        assert true == order[(k - 1) % n]
    # success = accuracy over the last 3n asks of the phase (all of them while k < 3n)
    correct = np.asarray(trace.correct)
    ks = np.asarray(trace.k)
    for j in range(len(trace)):
        n, k = trace.n_known[j], trace.k[j]
        window = correct[j - min(k, 3 * n) + 1:j + 1]
        assert trace.success[j] == pytest.approx(window.mean())
    # a new category comes exactly at the first iteration with s > 0.67 and k >= n
    crossing_iterations = {c["iteration"] for c in result.crossings}
    for j in range(len(trace)):
        crosses = trace.success[j] > 0.67 and ks[j] >= trace.n_known[j]
        assert crosses == (trace.iteration[j] in crossing_iterations)
    assert len(result.crossings) == 7
    # metrics from the trace
    wrong = int((~correct).sum())
    assert result.metrics["QCI"] == len(trace)
    assert result.metrics["AIC"] == pytest.approx((3 * 8 + wrong) / 8)
    assert result.metrics["GCA"] == pytest.approx(correct.mean())
    assert result.metrics["ACA"] == pytest.approx(np.mean([c["success"] for c in result.crossings]))


def test_unknown_counts_as_wrong_and_the_breakpoint_stops_the_run():
    data = views(n_categories=4, views_per_instance=40)  # 80 views: enough for 53 asks each
    result = run_teacher(data, ConstantAnswer("Unknown"), seed=0)
    assert result.stop_reason == "breakpoint"
    n = 2  # stuck on the second category: 3n asks, then 100 more without crossing
    assert result.metrics["QCI"] == 3 * n + 100
    assert result.metrics["TLC"] == 2 and result.metrics["learned"] == 1
    assert not any(result.trace.correct)
    assert result.metrics["GCA"] == 0.0
    assert result.metrics["AIC"] == pytest.approx((6 + 106) / 2)  # every ask corrected
    assert result.metrics["ACA"] == 0.0  # the success at the breakpoint


def test_breakpoint_parameter_is_respected():
    result = run_teacher(views(n_categories=3), ConstantAnswer(), seed=0,
                         config=TeacherConfig(breakpoint=10))
    assert result.metrics["QCI"] == 6 + 10


def test_lack_of_data_stops_when_the_category_to_ask_has_no_unseen_view():
    # 4 views per category: 3 are taught, 1 is left to ask
    data = synthetic_views(n_categories=5, instances_per_category=1, views_per_instance=4,
                           concentration=0.05, keypoints=(300, 300), seed=3)
    result = run_teacher(data, IncrementalNaiveBayes(), seed=2)
    assert result.stop_reason == "lack_of_data"
    # n = 2: both last views asked and answered right -> cross; n = 3: category 1 is empty
    assert result.metrics["QCI"] == 2 and all(result.trace.correct)
    assert result.metrics["TLC"] == 3 and len(result.crossings) == 1


def test_same_seed_same_run_other_seed_other_order():
    data = views(n_categories=6)
    a = run_teacher(data, IncrementalNaiveBayes(), seed=5)
    b = run_teacher(data, IncrementalNaiveBayes(), seed=5)
    c = run_teacher(data, IncrementalNaiveBayes(), seed=6)
    assert a.summary() == b.summary() and a.trace.view == b.trace.view
    assert a.category_order != c.category_order or a.trace.view != c.trace.view


def test_knn_learner_runs_the_same_protocol():
    data = views(n_categories=6)
    result = run_teacher(data, InstanceBasedLearner(distance="kl"), seed=1)
    assert result.stop_reason == "all_learned"
    assert 0.5 < result.metrics["GCA"] <= 1.0


def test_parallel_runs_equal_serial_runs_and_are_summarised():
    data = views(n_categories=5)
    serial = run_experiments(data, IncrementalNaiveBayes(), runs=3, seed=9, jobs=1)
    parallel = run_experiments(data, IncrementalNaiveBayes(), runs=3, seed=9, jobs=2)
    assert [r.summary() for r in serial] == [r.summary() for r in parallel]
    assert len({r.seed for r in serial}) == 3
    summary = summarise(serial)
    qci = [r.metrics["QCI"] for r in serial]
    assert summary["mean"]["QCI"] == pytest.approx(np.mean(qci))
    assert summary["std"]["QCI"] == pytest.approx(np.std(qci, ddof=1))
    assert [run["seed"] for run in summary["runs"]] == [r.seed for r in serial]


def test_global_accuracy_curve_ends_at_gca():
    result = run_teacher(views(n_categories=6), IncrementalNaiveBayes(), seed=4)
    n, accuracy = accuracy_by_categories(result)
    assert n.tolist() == list(range(2, 7))
    assert accuracy[-1] == pytest.approx(result.metrics["GCA"])


# -- bad input fails before the run starts -----------------------------------------
def _features(histograms, categories, n=None):
    n = len(categories)
    return ViewFeatures(histograms, np.asarray(categories, dtype=object),
                        np.asarray([f"i{i}" for i in range(n)]), np.asarray([f"v{i}" for i in range(n)]))


def test_empty_dataset():
    with pytest.raises(DatasetError, match="empty"):
        _features(np.zeros((0, 5)), [])


def test_category_with_fewer_than_four_views():
    X = np.ones((7, 5))
    data = _features(X, ["a"] * 4 + ["b"] * 3)
    with pytest.raises(DatasetError, match=r"fewer than 4 views.*b \(3\)"):
        SimulatedTeacher(data)
    with pytest.raises(DatasetError, match="fewer than 4"):
        run_experiments(data, IncrementalNaiveBayes(), runs=2)


def test_single_category_cannot_be_evaluated():
    with pytest.raises(DatasetError, match="at least 2 categories"):
        SimulatedTeacher(_features(np.ones((6, 3)), ["a"] * 6))


def test_label_in_the_wrong_form():
    with pytest.raises(LabelError):
        _features(np.ones((8, 3)), ["a"] * 4 + [None] * 4)
    with pytest.raises(LabelError):
        _features(np.ones((8, 3)), [0.5] * 8)


def test_histogram_of_the_wrong_length_and_nan():
    rows = [np.ones(5)] * 7 + [np.ones(4)]
    with pytest.raises(DatasetError, match="wrong length: view 7"):
        _features(rows, ["a"] * 4 + ["b"] * 4)
    X = np.ones((8, 5))
    X[6, 2] = np.nan
    with pytest.raises(HistogramError, match=r"NaN.*\[6\]"):
        _features(X, ["a"] * 4 + ["b"] * 4)


def test_bad_protocol_parameters():
    with pytest.raises(InvalidConfig):
        TeacherConfig(threshold=1.5)
    with pytest.raises(InvalidConfig):
        TeacherConfig(breakpoint=0)
    with pytest.raises(InvalidConfig, match="runs"):
        run_experiments(views(n_categories=3), IncrementalNaiveBayes(), runs=0)


# -- the command ---------------------------------------------------------------------
def test_teach_command_writes_summary_table_traces_and_plots(tmp_path):
    from graspling.evaluation.cli import main

    data = views(n_categories=5)
    path = data.save(tmp_path / "views.npz")
    out = tmp_path / "out"
    code = main(["teach", "--dataset", str(path), "--learner", "nb", "--runs", "3",
                 "--seed", "4", "--out", str(out)])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["command"] == "teach" and summary["seed"] == 4
    assert len(summary["runs"]) == 3
    for run in summary["runs"]:
        assert set(run) >= {"QCI", "TLC", "AIC", "GCA", "ACA", "stop_reason", "seed"}
        assert run["TLC"] == 5
    assert summary["mean"]["TLC"] == 5.0 and summary["std"]["TLC"] == 0.0
    expected = run_experiments(data, IncrementalNaiveBayes(), runs=3, seed=4)
    assert [r["QCI"] for r in summary["runs"]] == [r.metrics["QCI"] for r in expected]
    table = (out / "table.csv").read_text().splitlines()
    assert table[0].startswith("EXP#,#QCI,#TLC,#AIC,GCA (%),ACA (%)")
    assert len(table) == 1 + 3 + 2
    assert table[1].split(",")[1] == str(expected[0].metrics["QCI"])
    trace = (out / "traces" / "run_01.csv").read_text().splitlines()
    assert len(trace) == 1 + expected[0].metrics["QCI"]
    # every wrong answer of every run is counted once in confusions.csv
    rows = (out / "confusions.csv").read_text().splitlines()[1:]
    wrong = sum(r.metrics["QCI"] - round(r.metrics["GCA"] * r.metrics["QCI"]) for r in expected)
    assert sum(int(row.split(",")[2]) for row in rows) == wrong
    for name in ("global_accuracy.png", "learned_categories.png", "protocol_success.png"):
        image = __import__("matplotlib.image", fromlist=["imread"]).imread(out / name)
        assert image.shape[0] > 200 and image[..., :3].std() > 0.05  # a drawn, non-blank plot


def test_teach_command_bad_dataset_is_one_line_error(tmp_path, capsys):
    from graspling.evaluation.cli import EXIT_ERROR, main

    (tmp_path / "empty").mkdir()
    code = main(["teach", "--dataset", str(tmp_path / "empty"), "--runs", "1",
                 "--out", str(tmp_path / "out")])
    assert code == EXIT_ERROR
    assert "DatasetError" in capsys.readouterr().err


def test_unknown_rate_of_naive_bayes_is_in_the_metrics_and_the_trace(tmp_path):
    from graspling.concepts import IncrementalNaiveBayes
    from graspling.evaluation.metrics import write_trace

    data = synthetic_views(n_categories=6, views_per_instance=20, seed=2)
    strict = run_teacher(data, IncrementalNaiveBayes(unknown_threshold=0.999), seed=1)
    said_unknown = np.asarray(strict.trace.predicted) == "Unknown"
    assert said_unknown.any()
    assert strict.trace.unknown == said_unknown.tolist()
    assert strict.metrics["unknown_rate"] == pytest.approx(said_unknown.mean())
    assert not np.asarray(strict.trace.correct)[said_unknown].any()  # Unknown is always wrong
    closed = run_teacher(data, IncrementalNaiveBayes(unknown_threshold=0.0), seed=1)
    assert closed.metrics["unknown_rate"] == 0.0
    rows = write_trace(tmp_path / "t.csv", strict).read_text().splitlines()
    assert rows[0].split(",")[5] == "unknown"
    assert sum(int(r.split(",")[5]) for r in rows[1:]) == said_unknown.sum()


def test_confusions_count_the_wrong_answers_by_pair():
    from graspling.evaluation.metrics import confusions

    result = run_teacher(views(n_categories=4, views_per_instance=40), ConstantAnswer("Unknown"),
                         seed=0)
    rows = confusions([result])
    assert sum(r["count"] for r in rows) == result.metrics["QCI"]  # every ask was wrong
    assert {r["answer"] for r in rows} == {"Unknown"}
    assert all(r["share_of_asks"] == 1.0 for r in rows)
    last = confusions([result], last_phase_only=True)
    assert sum(r["count"] for r in last) == result.metrics["QCI"]  # one phase only


KILLED_TEACH = """
import os, signal, sys
from graspling.concepts import IncrementalNaiveBayes
from graspling.evaluation.cli import main

calls = 0
original = IncrementalNaiveBayes.partial_fit


def dies_mid_run(self, X, y, **kwargs):  # the process is killed at its N-th lesson
    global calls
    calls += 1
    if calls == int(os.environ["KILL_AT"]):
        os.kill(os.getpid(), signal.SIGKILL)
    return original(self, X, y, **kwargs)


IncrementalNaiveBayes.partial_fit = dies_mid_run
code = main(sys.argv[1:])
print(f"lessons={calls}", file=sys.stderr)
sys.exit(code)
"""


@pytest.mark.slow
def test_teach_with_memory_resumes_after_a_kill_and_equals_an_uninterrupted_run(tmp_path):
    import os
    import signal
    import subprocess
    import sys

    from graspling.evaluation.cli import main

    data = views(n_categories=12, views_per_instance=20, concentration=4.0)
    path = data.save(tmp_path / "views.npz")
    args = ["teach", "--dataset", str(path), "--learner", "nb", "--runs", "2", "--seed", "5",
            "--memory", str(tmp_path / "memory")]
    assert main(["teach", "--dataset", str(path), "--learner", "nb", "--runs", "2",
                 "--seed", "5", "--out", str(tmp_path / "plain")]) == 0
    plain = json.loads((tmp_path / "plain" / "summary.json").read_text())

    def lessons_of(run):  # partial_fit calls: one per taught category, one per correction
        return run["TLC"] + round(run["AIC"] * run["TLC"]) - 3 * run["TLC"]

    lessons = lessons_of(plain["runs"][0])
    assert lessons >= 9
    # killed a third into the first run, and again a third later (resumed, then killed)
    for kill_at in (lessons // 3, lessons // 3):
        child = subprocess.run([sys.executable, "-c", KILLED_TEACH, *args,
                                "--out", str(tmp_path / "killed")],
                               env={**os.environ, "KILL_AT": str(kill_at)}, capture_output=True)
        assert child.returncode == -signal.SIGKILL, child.stderr.decode()[-2000:]
    child = subprocess.run([sys.executable, "-c", KILLED_TEACH, *args,
                            "--out", str(tmp_path / "resumed")],
                           env={**os.environ, "KILL_AT": "1000000"}, capture_output=True)
    assert child.returncode == 0, child.stderr.decode()[-2000:]
    # each killed process finished (and stored) the lessons before the one it died in;
    # the resumed one does only the rest
    done_before = 2 * (lessons // 3 - 1)
    total = lessons_of(plain["runs"][0]) + lessons_of(plain["runs"][1])
    assert f"lessons={total - done_before}" in child.stderr.decode()
    resumed = json.loads((tmp_path / "resumed" / "summary.json").read_text())
    assert resumed["runs"] == plain["runs"]
    for name in ("run_01.csv", "run_02.csv"):
        assert ((tmp_path / "resumed" / "traces" / name).read_text()
                == (tmp_path / "plain" / "traces" / name).read_text())
    # started once more, the finished runs learn nothing new and report the same
    assert main(args + ["--out", str(tmp_path / "again")]) == 0
    again = json.loads((tmp_path / "again" / "summary.json").read_text())
    assert again["runs"] == plain["runs"]
