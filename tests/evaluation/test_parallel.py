"""The one joblib/Dask switch every many-job command goes through."""

from __future__ import annotations

import doctest

import pytest

from graspling.errors import InvalidConfig
from graspling.evaluation import parallel
from graspling.evaluation.parallel import child_seeds, run_jobs


def _square_after(x, delay_rank):
    import time

    time.sleep(0.01 * delay_rank)
    return x * x


def test_docstring_examples():
    result = doctest.testmod(parallel)
    assert result.attempted > 0 and result.failed == 0


def test_results_come_back_in_job_order_and_stream_to_the_callback():
    seen = []
    args = [(x, 4 - x) for x in range(5)]   # the first jobs finish last
    out = run_jobs(_square_after, args, jobs=2, on_result=lambda i, r: seen.append((i, r)))
    assert out == [0, 1, 4, 9, 16]
    assert seen == list(enumerate(out))


def test_child_seeds_do_not_depend_on_how_many_are_drawn():
    assert child_seeds(3, 2) == child_seeds(3, 5)[:2]
    assert child_seeds(3, 4) != child_seeds(4, 4)


@pytest.mark.parametrize("jobs", [0, True, 1.5, "2"])
def test_bad_job_counts_are_named(jobs):
    with pytest.raises(InvalidConfig, match="jobs"):
        run_jobs(abs, [(1,)], jobs=jobs)


def test_the_same_jobs_on_a_local_dask_cluster():
    distributed = pytest.importorskip("distributed", reason="dask[distributed] is an optional extra")
    args = [(x, 0) for x in range(6)]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster.scheduler_address) as observer, \
                distributed.get_task_stream(client=observer) as stream:
            seen = []
            out = run_jobs(_square_after, args, scheduler=cluster.scheduler_address,
                           on_result=lambda i, r: seen.append(i))
        assert len(stream.data) >= 1          # the jobs really ran on the cluster
    assert out == [x * x for x in range(6)] and seen == list(range(6))


@pytest.mark.parametrize("command", ["teach", "sweep", "grasp-trials", "render-dataset",
                                     "render-scenes", "eval-segmentation", "acquire",
                                     "mlda-eval", "lmlda-eval"])
def test_every_many_job_command_takes_jobs_and_a_scheduler(command):
    import argparse

    from graspling.evaluation.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    options = {o for a in sub.choices[command]._actions for o in a.option_strings}
    assert {"--jobs", "--scheduler"} <= options
