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
