"""The README's commands are the ones CI and users run."""

from conftest import ROOT


def _commands():
    text = (ROOT / "README.md").read_text()
    return [line for line in text.splitlines() if line.startswith("python3 -m venv .venv")]


def test_readme_has_the_two_set_up_commands():
    cmds = _commands()
    assert len(cmds) == 2
    assert "mmsqa demo" in cmds[0] and "pytest" in cmds[1]


def test_ci_runs_exactly_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert _commands()[1] in ci
