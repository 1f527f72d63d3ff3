"""Configuration dataclasses: one per pipeline stage, built from keywords or TOML.

A stage's configuration subclasses :class:`StageConfig`, declares its fields with
the papers' defaults, and checks them in ``validate`` (called on construction), so
that a wrong value fails where it is written, not deep inside a run.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any, TypeVar

from .errors import InvalidConfig

C = TypeVar("C", bound="StageConfig")


@dataclasses.dataclass(frozen=True)
class StageConfig:
    """Base of every stage configuration (frozen, validated on construction)."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise :class:`InvalidConfig` for a value out of range; subclasses extend it."""

    # -- construction ------------------------------------------------------
    @classmethod
    def from_dict(cls: type[C], values: dict[str, Any] | None = None, **overrides: Any) -> C:
        """Build from a mapping (unknown keys are an error), nested configs included."""
        merged = {**(values or {}), **overrides}
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(merged) - set(fields))
        if unknown:
            raise InvalidConfig(f"{cls.__name__}: unknown option(s) {unknown}; "
                                f"known: {sorted(fields)}")
        kwargs = {}
        for name, value in merged.items():
            default = fields[name].default
            factory = fields[name].default_factory
            template = default if default is not dataclasses.MISSING else (
                factory() if factory is not dataclasses.MISSING else None)
            if isinstance(template, StageConfig) and isinstance(value, dict):
                # a nested table changes the field's own default (which may not be
                # its class's defaults, e.g. GraspConfig.for_jaco), key by key
                value = template.updated(value)
            elif isinstance(template, tuple) and isinstance(value, list):
                value = tuple(value)
            kwargs[name] = value
        return cls(**kwargs)

    @classmethod
    def from_toml(cls: type[C], path: str | Path, section: str | None = None) -> C:
        """Build from a TOML file, optionally from one ``[section]`` of it."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise InvalidConfig(f"cannot read configuration {path}: {exc}") from exc
        if section is not None:
            if section not in data:
                raise InvalidConfig(f"{path}: no [{section}] section")
            data = data[section]
        return cls.from_dict(data)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready mapping of every field (nested configs as mappings)."""
        return dataclasses.asdict(self)

    def replace(self: C, **changes: Any) -> C:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def updated(self: C, values: dict[str, Any]) -> C:
        """A copy with the fields of a mapping changed; a nested mapping changes a
        nested configuration's fields the same way (unknown keys are an error)."""
        fields = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(values) - fields)
        if unknown:
            raise InvalidConfig(f"{type(self).__name__}: unknown option(s) {unknown}; "
                                f"known: {sorted(fields)}")
        changes = {}
        for name, value in values.items():
            current = getattr(self, name)
            if isinstance(current, StageConfig) and isinstance(value, dict):
                value = current.updated(value)
            elif isinstance(current, tuple) and isinstance(value, list):
                value = tuple(value)
            changes[name] = value
        return self.replace(**changes)


# -- small validators shared by the stage configs ----------------------------
def _is_number(value: Any) -> bool:
    # bool is an int subclass, but ``True`` is never meant as a length or a factor
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def require_positive(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not _is_number(value) or not math.isfinite(value) or value <= 0:
            raise InvalidConfig(f"{owner}.{name} must be a positive finite number, got {value!r}")


def require_non_negative(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not _is_number(value) or not math.isfinite(value) or value < 0:
            raise InvalidConfig(f"{owner}.{name} must be a non-negative finite number, got {value!r}")


def require_range(owner: str, name: str, low: float, high: float) -> None:
    if not (math.isfinite(low) and math.isfinite(high)) or low > high:
        raise InvalidConfig(f"{owner}.{name}: need min <= max, got [{low}, {high}]")


def require_probability(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not _is_number(value) or not 0.0 <= value <= 1.0:
            raise InvalidConfig(f"{owner}.{name} must lie in [0, 1], got {value!r}")
