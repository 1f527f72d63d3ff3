"""Independent jobs on local processes or a Dask cluster, through one switch.

Every command that runs many independent jobs (teacher runs, grasp trials,
rendered objects, scored scenes, acquired objects, sweep folds) hands them to
:func:`run_jobs`. ``jobs`` sets joblib's local worker count; ``scheduler``, the
address of a Dask distributed scheduler, sends the same calls to its workers
through joblib's ``dask`` backend instead, so a user with a cluster switches by
configuration, not by new code. Results come back in job order whatever finishes
first, with one progress bar. :func:`child_seeds` derives the jobs' seeds from
one seed with :class:`numpy.random.SeedSequence`, so a job's seed never depends
on how many jobs run beside it.

>>> run_jobs(pow, [(2, 3), (3, 2)])
[8, 9]
>>> len(set(child_seeds(7, 5)))
5
"""

from __future__ import annotations

import contextlib
from typing import Any, Callable, Iterable, Sequence

import numpy as np
from graspling.errors import InvalidConfig

__all__ = ["run_jobs", "child_seeds", "add_parallel_arguments", "dask_client"]


def child_seeds(seed: int, n: int) -> list[int]:
    """``n`` independent seeds spawned from ``seed`` (``SeedSequence.spawn``)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise InvalidConfig(f"the number of seeds must be a non-negative integer, got {n!r}")
    children = np.random.SeedSequence(int(seed)).spawn(int(n))
    return [int(child.generate_state(1)[0]) for child in children]


def check_jobs(jobs: int) -> int:
    """joblib's ``n_jobs``: a positive count or a negative one (-1: all cores)."""
    if isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or jobs == 0:
        raise InvalidConfig(f"jobs must be a non-zero integer (-1: all cores), got {jobs!r}")
    return int(jobs)


@contextlib.contextmanager
def dask_client(address: str, timeout: float = 30.0):
    """A Dask distributed client for ``address``, closed on exit."""
    try:
        from distributed import Client
    except ImportError as exc:
        raise InvalidConfig("--scheduler needs Dask's distributed scheduler: "
                            "pip install 'graspling[dask]'") from exc
    try:
        client = Client(address, timeout=timeout, set_as_default=True)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InvalidConfig(f"cannot reach the Dask scheduler at {address!r}: {exc}") from exc
    try:
        yield client
    finally:
        client.close()


def run_jobs(function: Callable[..., Any], arguments: Iterable[Sequence[Any]], jobs: int = 1,
             scheduler: str | None = None, progress: bool = False, desc: str | None = None,
             unit: str = "job", total: int | None = None, scheduler_timeout: float = 30.0,
             on_result: Callable[[int, Any], None] | None = None) -> list[Any]:
    """``[function(*a) for a in arguments]``, on ``jobs`` local workers or a Dask cluster.

    Parameters
    ----------
    function : a picklable (module-level) callable.
    arguments : one tuple of positional arguments per job. Keep them small: each
        job ships its arguments to a worker (pass a path, not a loaded dataset).
    jobs : joblib's ``n_jobs`` (1: in this process; -1: all cores).
    scheduler : address of a Dask distributed scheduler (``tcp://host:8786``), or None.
    progress, desc, unit : a tqdm progress bar over the jobs.
    on_result : called as ``on_result(index, result)`` as each result arrives (in
        job order), e.g. to stream results into a cache so a killed run keeps them.
    """
    from joblib import Parallel, delayed, parallel_config
    from tqdm.auto import tqdm

    jobs = check_jobs(jobs)
    arguments = list(arguments)
    bar = tqdm(total=len(arguments) if total is None else total, desc=desc, unit=unit,
               disable=not progress)
    results: list[Any] = []
    tasks = (delayed(function)(*a) for a in arguments)
    with contextlib.ExitStack() as stack:
        if scheduler:
            stack.enter_context(dask_client(scheduler, scheduler_timeout))
            stack.enter_context(parallel_config(backend="dask"))
        else:
            stack.enter_context(parallel_config(n_jobs=jobs))
        stack.callback(bar.close)
        for index, result in enumerate(Parallel(return_as="generator")(tasks)):
            results.append(result)
            if on_result is not None:
                on_result(index, result)
            bar.update(1)
    return results


def add_parallel_arguments(parser, what: str = "jobs") -> None:
    """``--jobs J`` and ``--scheduler ADDRESS``, the same on every command."""
    parser.add_argument("--jobs", type=int, default=1,
                        help=f"parallel {what} on local processes (joblib; -1: all cores)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help=f"run the {what} on a Dask distributed scheduler at ADDRESS "
                             "instead (needs graspling[dask])")
