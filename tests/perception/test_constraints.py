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


def test_c_edge_in_an_image_rejects_only_objects_the_view_cuts_off_or_that_overhang():
    config = ConstraintConfig(edge_margin=0.03, image_margin=2)
    near = np.array([[0.48, 0.0, 0.05], [0.4, 0.0, 0.05]])
    shape = (120, 160)
    inside = np.array([10 * 160 + 20, 50 * 160 + 80])           # rows 10-50, cols 20-80
    assert check_edge(near, HULL, config, inside, shape) is None
    # a pixel in the image's last column but one: cut off by the view
    cut = np.r_[inside, 30 * 160 + 158]
    assert "1 px from the image border < image_margin 2 px" in check_edge(near, HULL, config, cut, shape)
    # a point beyond the hull hangs over the table's edge, whatever the image says
    over = np.vstack([near, [[0.52, 0.0, 0.05]]])
    assert check_edge(over, HULL, config, inside, shape).startswith("C_edge: -0.020 m")
    # without pixels, or with the image test off, the hull alone decides
    assert check_edge(near, HULL, config).startswith("C_edge: 0.020 m")
    assert check_edge(near, HULL, ConstraintConfig(edge_margin=0.03, image_margin=None),
                      inside, shape).startswith("C_edge: 0.020 m")


def test_constraint_config_is_validated():
    with pytest.raises(InvalidConfig):
        ConstraintConfig(min_size=0.6, max_size=0.5)
    with pytest.raises(InvalidConfig):
        ConstraintConfig(edge_margin=-1)
    for bad in (-1, 1.5, True, "2"):
        with pytest.raises(InvalidConfig, match="image_margin"):
            ConstraintConfig(image_margin=bad)
