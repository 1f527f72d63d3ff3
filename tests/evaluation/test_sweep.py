"""graspling sweep: Table 1 by instance-grouped cross-validation of a pipeline."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.metrics import f1_score
from sklearn.model_selection import GroupKFold

from graspling.concepts import IncrementalNaiveBayes
from graspling.evaluation.datasets import load_dataset
from graspling.evaluation.sweep import (BagOfWordsRepresentation, SpinImageBank, run_sweep,
                              table1_param_grid)
from graspling.errors import DatasetError, InvalidConfig
from tests.evaluation.test_datasets import write_washington

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("spin-cache")


@pytest.fixture(scope="module")
def shapes(tmp_path_factory):
    root = tmp_path_factory.mktemp("shapes")
    return load_dataset(write_washington(root / "rgbd", categories=("ball", "box", "can"),
                                         instances=3, views=2))


def test_table1_grid_varies_one_parameter_at_a_time():
    grid = table1_param_grid()
    assert [list(g) for g in grid] == [["representation__voxel_size"],
                                       ["representation__dictionary_size"],
                                       ["representation__image_width"],
                                       ["representation__support_length"]]
    assert sum(len(v) for g in grid for v in g.values()) == 14  # the 14 columns of Table 1


def test_sweep_scores_equal_a_hand_made_grouped_cross_validation(shapes, cache):
    grid = {"voxel_size": (0.02,), "dictionary_size": (6, 10)}
    result = run_sweep(shapes, folds=3, grid=grid, cache_dir=cache, dictionary_pool=1500)
    assert [(r["parameter"], r["value"]) for r in result.rows] == [
        ("voxel_size", 0.02), ("dictionary_size", 6), ("dictionary_size", 10)]
    assert result.n_instances == 9 and result.n_views == 18
    # the same numbers by hand: folds grouped by instance, F1 averaged over categories
    bank = SpinImageBank(shapes, cache)
    y, groups = shapes.categories(), shapes.instances()
    X = np.arange(len(y)).reshape(-1, 1)
    scores = []
    for train, test in GroupKFold(n_splits=3).split(X, y, groups):
        assert not set(groups[train]) & set(groups[test])  # no object on both sides
        rep = BagOfWordsRepresentation(bank=bank, voxel_size=0.01, dictionary_size=10,
                                       dictionary_pool=1500).fit(X[train])
        nb = IncrementalNaiveBayes(unknown_threshold=0.0).fit(rep.transform(X[train]), y[train])
        scores.append(f1_score(y[test], nb.predict(rep.transform(X[test])), average="macro"))
    np.testing.assert_allclose(result.rows[2]["fold_f1"], scores)
    assert result.rows[2]["mean_f1"] == pytest.approx(np.mean(scores))
    # balls, boxes and cans are told apart well above chance (1/3)
    assert max(r["mean_f1"] for r in result.rows) > 0.6
    assert result.best["mean_f1"] == max(r["mean_f1"] for r in result.rows)


def test_too_few_instances_for_the_folds_and_unknown_parameters(shapes):
    with pytest.raises(DatasetError, match="at least 10 instances"):
        run_sweep(shapes, folds=10)
    with pytest.raises(InvalidConfig, match="unknown sweep parameter"):
        run_sweep(shapes, folds=3, grid={"colour": (1, 2)})


def test_sweep_command_writes_table_json_and_plot(shapes, cache, tmp_path):
    from graspling.evaluation.cli import main

    out = tmp_path / "out"
    code = main(["sweep", "--dataset", str(shapes.root), "--folds", "3", "--voxel-sizes", "0.02",
                 "--dictionary-sizes", "8", "--image-widths", "4", "--support-lengths", "0.05",
                 "--dictionary-pool", "1500", "--cache-dir", str(cache),
                 "--out", str(out)])
    assert code == 0
    record = json.loads((out / "sweep.json").read_text())
    assert record["command"] == "sweep" and record["folds"] == 3
    assert len(record["rows"]) == 4 and set(record["best_per_parameter"]) == {
        "voxel_size", "dictionary_size", "image_width", "support_length"}
    lines = (out / "table.csv").read_text().splitlines()
    assert lines[0] == "parameter,value,average_f1,std_f1" and len(lines) == 5
    from matplotlib.image import imread

    image = imread(out / "sweep.png")
    assert image.shape[1] > 600 and image[..., :3].std() > 0.05
