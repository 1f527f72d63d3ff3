"""The shared base of the stage configurations and the error hierarchy."""

from __future__ import annotations

import dataclasses

import pytest

import graspling
from graspling.config import (StageConfig, require_non_negative, require_positive,
                              require_probability, require_range)
from graspling.errors import GrasplingError, InvalidConfig, UnknownCategory


@dataclasses.dataclass(frozen=True)
class Inner(StageConfig):
    size: float = 0.01

    def validate(self) -> None:
        require_positive("Inner", size=self.size)


@dataclasses.dataclass(frozen=True)
class Outer(StageConfig):
    name: str = "x"
    bounds: tuple = (0.0, 1.0)
    inner: Inner = dataclasses.field(default_factory=Inner)

    def validate(self) -> None:
        require_range("Outer", "bounds", *self.bounds)


def test_from_dict_builds_nested_configs_and_tuples():
    config = Outer.from_dict({"inner": {"size": 0.5}, "bounds": [0.1, 0.2]})
    assert config.inner == Inner(size=0.5)
    assert config.bounds == (0.1, 0.2)
    assert config.to_dict() == {"name": "x", "bounds": (0.1, 0.2), "inner": {"size": 0.5}}


@dataclasses.dataclass(frozen=True)
class Pair(StageConfig):
    size: float = 0.01
    count: int = 1


@dataclasses.dataclass(frozen=True)
class Holder(StageConfig):
    pair: Pair = dataclasses.field(default_factory=lambda: Pair(size=0.2, count=5))


def test_a_nested_table_changes_the_fields_own_default_key_by_key():
    # the field's default is not its class's defaults: a table naming one key keeps the rest
    assert Holder.from_dict({"pair": {"count": 7}}).pair == Pair(size=0.2, count=7)
    with pytest.raises(InvalidConfig, match="unknown option.*'cont'"):
        Holder.from_dict({"pair": {"cont": 7}})


def test_a_toml_grasp_table_keeps_the_jaco_checks():
    from graspling.evaluation.grasp_trials import GraspTrialsConfig
    from graspling.grasping import GraspConfig

    config = GraspTrialsConfig.from_dict({"grasp": {"strategy_bonus": 0.0}})
    assert config.grasp == GraspConfig.for_jaco(strategy_bonus=0.0)


def test_unknown_option_is_named():
    with pytest.raises(InvalidConfig, match="unknown option.*'sise'"):
        Outer.from_dict({"sise": 3})


def test_values_are_checked_on_construction_and_on_replace():
    with pytest.raises(InvalidConfig, match="Inner.size"):
        Inner(size=0.0)
    with pytest.raises(InvalidConfig, match="bounds"):
        Outer().replace(bounds=(2.0, 1.0))
    assert Outer().replace(name="y").name == "y"


def test_from_toml_reads_a_section(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[outer]\nname = 'table'\n[outer.inner]\nsize = 0.02\n")
    config = Outer.from_toml(path, section="outer")
    assert config.name == "table" and config.inner.size == 0.02
    with pytest.raises(InvalidConfig, match=r"no \[missing\] section"):
        Outer.from_toml(path, section="missing")
    with pytest.raises(InvalidConfig, match="cannot read configuration"):
        Outer.from_toml(tmp_path / "absent.toml")
    path.write_text("[outer\n")
    with pytest.raises(InvalidConfig, match="cannot read configuration"):
        Outer.from_toml(path)


@pytest.mark.parametrize("check, value", [
    (require_positive, -1.0), (require_positive, float("nan")), (require_positive, "1"),
    (require_non_negative, -0.1), (require_non_negative, float("inf")),
    (require_probability, 1.5), (require_probability, -0.01),
    (require_probability, True), (require_positive, True)])
def test_validators_refuse_bad_values(check, value):
    with pytest.raises(InvalidConfig, match="S.v"):
        check("S", v=value)


def test_validators_accept_good_values():
    require_positive("S", v=1)
    require_non_negative("S", v=0.0)
    require_probability("S", v=0.0, w=1.0)
    require_range("S", "r", 1.0, 1.0)


def test_every_error_is_exported_and_rooted_at_grasplingerror():
    assert graspling.__all__[0] == "__version__"
    for name in graspling.__all__[1:]:
        assert issubclass(getattr(graspling, name), GrasplingError)
    # input errors are also ValueErrors; a missing category reads as its message
    assert issubclass(InvalidConfig, ValueError)
    assert str(UnknownCategory("unknown category 'cup'")) == "unknown category 'cup'"
