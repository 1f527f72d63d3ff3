"""The README's library example runs as written and says what it claims."""

from __future__ import annotations

import re

from tests.helpers import ROOT


def test_readme_library_example_runs(tmp_path, monkeypatch, capsys):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "the README has a Python example"
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)
    out = capsys.readouterr().out
    assert "3 objects" in out
    # the learner restored from LevelDB answers exactly as the one that was saved
    views = namespace["views"]
    histograms = [v.histogram for v in views]
    assert list(namespace["same"].predict(histograms)) == list(namespace["learner"].predict(histograms))
    assert (tmp_path / "robot_memory").is_dir()


def test_readme_names_the_two_commands():
    text = (ROOT / "README.md").read_text()
    assert "make demo" in text and "make test" in text
