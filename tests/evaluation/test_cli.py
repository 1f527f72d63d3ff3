"""The command line's shared conventions: exit statuses, --config, --library, --jobs."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from graspling.evaluation.cli import EXIT_ERROR, EXIT_USAGE, build_parser, main
from graspling.evaluation.commands._options import (add_config_argument, add_library_argument,
                                                    load_config)
from graspling.errors import InvalidConfig
from graspling.grasping import GraspConfig


def test_usage_errors_exit_2_and_named_errors_exit_3(tmp_path, capsys):
    assert main([]) == EXIT_USAGE == 2
    with pytest.raises(SystemExit) as stop:
        main(["teach", "--no-such-option"])
    assert stop.value.code == EXIT_USAGE
    (tmp_path / "empty").mkdir()
    assert main(["teach", "--dataset", str(tmp_path / "empty"), "--out", str(tmp_path / "o")]) \
        == EXIT_ERROR == 3
    assert "DatasetError" in capsys.readouterr().err


def test_the_installed_command_exits_with_the_documented_status(tmp_path):
    done = subprocess.run([sys.executable, "-m", "graspling.evaluation.cli", "segment",
                           str(tmp_path / "absent.pcd"), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == EXIT_ERROR, done.stderr
    assert done.stderr.strip().count("\n") == 0 and "error" in done.stderr


def test_config_file_section_or_top_level(tmp_path):
    parser = argparse.ArgumentParser()
    add_config_argument(parser, "grasp")
    sectioned = tmp_path / "a.toml"
    sectioned.write_text("[grasp]\ngripper_max_width = 0.1\n")
    plain = tmp_path / "b.toml"
    plain.write_text("gripper_max_width = 0.09\n")
    assert load_config(parser.parse_args([]), GraspConfig) == GraspConfig()
    assert load_config(parser.parse_args(["--config", str(sectioned)]), GraspConfig).gripper_max_width == 0.1
    assert load_config(parser.parse_args(["--config", str(plain)]), GraspConfig).gripper_max_width == 0.09
    broken = tmp_path / "c.toml"
    broken.write_text("gripper_max_width = [\n")
    with pytest.raises(InvalidConfig, match="cannot read configuration"):
        load_config(parser.parse_args(["--config", str(broken)]), GraspConfig)
    unknown = tmp_path / "d.toml"
    unknown.write_text("[grasp]\nno_such_field = 1\n")
    with pytest.raises(InvalidConfig, match="no_such_field"):
        load_config(parser.parse_args(["--config", str(unknown)]), GraspConfig)


def test_library_option_keeps_the_older_spelling():
    parser = argparse.ArgumentParser()
    add_library_argument(parser, legacy_objects=True)
    assert parser.parse_args([]).library == "builtin"
    assert parser.parse_args(["--library", "pybullet"]).library == "pybullet"
    assert parser.parse_args(["--objects", "/meshes"]).library == "/meshes"


@pytest.mark.parametrize("command", ["grasp-trials", "render-dataset", "serve-meal", "acquire"])
def test_every_command_with_an_object_library_calls_it_library(command):
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    options = {o for a in sub.choices[command]._actions for o in a.option_strings}
    assert "--library" in options
