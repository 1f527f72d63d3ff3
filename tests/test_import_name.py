"""The library installs under the one name ``graspling`` and nothing else.

A user's script sits beside folders called ``graspling``, ``memory`` and
``perception`` (a cache folder, their own modules); importing the library from
there must load every module from this distribution and none of theirs.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from importlib import metadata
from pathlib import Path

import graspling

PACKAGES = ("perception", "grasping", "concepts", "memory", "sim", "evaluation")


def test_every_module_comes_from_the_distribution_beside_foreign_folders(tmp_path):
    (tmp_path / "graspling").mkdir()  # an empty folder: a namespace-package candidate
    for name in ("memory", "perception"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text("raise ImportError('foreign package')\n")
    script = tmp_path / "robot.py"
    script.write_text(textwrap.dedent(f"""
        import json, sys
        import graspling.perception, graspling.memory, graspling.grasping
        import graspling.concepts, graspling.sim, graspling.evaluation.cli
        mods = {{name: getattr(m, "__file__", None) for name, m in sys.modules.items()
                if name.split(".")[0] in ("graspling",) + {PACKAGES!r}}}
        print(json.dumps(mods))
    """))
    out = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    modules = json.loads(out.stdout.strip().splitlines()[-1])
    home = Path(graspling.__file__).resolve().parent
    assert "graspling.evaluation.cli" in modules
    foreign = {name: f for name, f in modules.items()
               if name.split(".")[0] != "graspling" or f is None
               or not Path(f).resolve().is_relative_to(Path(home).parent)
               or Path(f).resolve().is_relative_to(tmp_path)}
    assert foreign == {}


def test_the_distribution_installs_no_other_top_level_name():
    dist = metadata.distribution("graspling")
    tops = {Path(f).parts[0] for f in dist.files or []
            if not Path(f).parts[0].endswith((".dist-info", ".pth"))
            and not str(f).startswith("..")}
    assert tops <= {"graspling"}
    top_level = (dist.read_text("top_level.txt") or "graspling").split()
    assert set(top_level) == {"graspling"}
    script = dist.entry_points.select(group="console_scripts", name="graspling")
    assert [ep.value for ep in script] == ["graspling.evaluation.cli:main"]
