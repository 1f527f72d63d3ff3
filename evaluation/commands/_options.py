"""Options every command spells the same way: ``--config``, ``--library``, ``--jobs``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TypeVar

import tomllib
from graspling.errors import InvalidConfig

from ..parallel import add_parallel_arguments

__all__ = ["add_config_argument", "load_config", "add_library_argument", "add_parallel_arguments"]

C = TypeVar("C")


def add_config_argument(parser, section: str) -> None:
    """``--config FILE``: a TOML file whose ``[section]`` table sets the stage's fields."""
    parser.add_argument("--config", default=None, metavar="TOML",
                        help=f"TOML file with a [{section}] table of settings (a file holding "
                             "only that table's keys at the top level is read too)")
    parser.set_defaults(config_section=section)


def read_config_table(path: str | Path, section: str) -> dict:
    """The ``[section]`` table of a TOML file, or its top level when it has no such table."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InvalidConfig(f"cannot read configuration {path}: {exc}") from exc
    table = data.get(section, data)
    if not isinstance(table, dict):
        raise InvalidConfig(f"{path}: [{section}] must be a table, got {type(table).__name__}")
    return table


def load_config(args, cls: type[C]) -> C:
    """The command's configuration: ``cls()`` with the ``--config`` file's table applied."""
    if getattr(args, "config", None) is None:
        return cls()
    return cls.from_dict(read_config_table(args.config, args.config_section))


def add_library_argument(parser, legacy_objects: bool = False) -> None:
    """``--library``: the object library (builtin, pybullet or a folder of meshes).

    ``legacy_objects`` also accepts the older spelling ``--objects`` for it.
    """
    parser.add_argument("--library", default="builtin", metavar="LIBRARY",
                        help="object library: builtin, pybullet or a folder of meshes "
                             "(OCRTOC layout or category/instance/mesh)")
    if legacy_objects:
        parser.add_argument("--objects", dest="library", default=argparse.SUPPRESS,
                            help=argparse.SUPPRESS)
