"""The --scheduler switch: the same joblib runs on a Dask distributed cluster."""

from __future__ import annotations

import pytest

from graspling.concepts import IncrementalNaiveBayes
from graspling.evaluation.datasets import synthetic_views
from graspling.evaluation.teacher import run_experiments

distributed = pytest.importorskip("distributed", reason="dask[distributed] is an optional extra")


def test_two_experiments_on_a_local_dask_cluster_equal_the_joblib_runs():
    views = synthetic_views(n_categories=5, instances_per_category=2, views_per_instance=12, seed=1)
    local = run_experiments(views, IncrementalNaiveBayes(), runs=2, seed=3, jobs=1)
    # two worker threads: with a single one joblib would run the batch in the caller
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster.scheduler_address) as observer, \
                distributed.get_task_stream(client=observer) as stream:
            on_dask = run_experiments(views, IncrementalNaiveBayes(), runs=2, seed=3,
                                      scheduler=cluster.scheduler_address)
        # the runs really went through the cluster's scheduler and worker
        assert len(stream.data) >= 1
    assert [r.summary() for r in on_dask] == [r.summary() for r in local]
    assert [r.trace.view for r in on_dask] == [r.trace.view for r in local]


def test_unreachable_scheduler_is_a_named_error():
    from graspling.errors import InvalidConfig

    views = synthetic_views(n_categories=3, instances_per_category=1, views_per_instance=6, seed=1)
    with pytest.raises(InvalidConfig, match="Dask scheduler"):
        run_experiments(views, IncrementalNaiveBayes(), runs=1,
                        scheduler="tcp://127.0.0.1:9", scheduler_timeout=2)


@pytest.mark.slow
def test_feature_extraction_on_a_local_dask_cluster_equals_the_local_one(tmp_path):
    import numpy as np

    from graspling.evaluation.datasets import load_dataset
    from graspling.evaluation.features import RepresentationConfig, compute_features

    from .test_datasets import write_washington

    ds = load_dataset(write_washington(tmp_path / "rgbd"))
    config = RepresentationConfig(voxel_size=0.02, dictionary_size=8)
    local = compute_features(ds, config, cache_dir=tmp_path / "a")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster.scheduler_address) as observer, \
                distributed.get_task_stream(client=observer) as stream:
            on_dask = compute_features(ds, config, cache_dir=tmp_path / "b", batch_size=4,
                                       scheduler=cluster.scheduler_address)
        assert len(stream.data) >= 1
    np.testing.assert_array_equal(on_dask.histograms, local.histograms)
