"""Detection constraints C_size and C_edge (Eq. 2), with the reason recorded."""

import numpy as np
import pytest

from graspling.errors import InvalidConfig
from graspling.perception.constraints import ConstraintConfig, check_edge, check_size
from graspling.perception.prism import table_hull
from graspling.perception.types import OrientedBox, TablePlane

PLANE = TablePlane([0, 0, 1.0], 0.0)
HULL = table_hull(PLANE, np.array([[x, y, 0.0] for x in (-0.5, 0.5) for y in (-0.5, 0.5)]))


def _box(extent):
    return OrientedBox(np.zeros(3), np.eye(3), extent)


def test_c_size_accepts_graspable_and_names_the_failure():
    config = ConstraintConfig(min_size=0.02, max_size=0.5)
    assert check_size(_box([0.1, 0.05, 0.2]), config) is None
    assert check_size(_box([0.01, 0.01, 0.015]), config).startswith("C_size: largest side 0.015")
    assert "> max_size" in check_size(_box([0.7, 0.2, 0.02]), config)


def test_c_edge_rejects_objects_near_the_table_border():
    config = ConstraintConfig(edge_margin=0.03)
    centre = np.array([[0.0, 0.0, 0.05], [0.05, 0.0, 0.1]])
    assert check_edge(centre, HULL, config) is None
    near = np.array([[0.48, 0.0, 0.05], [0.4, 0.0, 0.05]])
    reason = check_edge(near, HULL, config)
    assert reason.startswith("C_edge: 0.020 m from the table edge")
    assert check_edge(near, HULL, ConstraintConfig(edge_margin=0.0)) is None


def test_constraint_config_is_validated():
    with pytest.raises(InvalidConfig):
        ConstraintConfig(min_size=0.6, max_size=0.5)
    with pytest.raises(InvalidConfig):
        ConstraintConfig(edge_margin=-1)
