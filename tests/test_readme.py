"""The README's commands are the ones CI and users run; the docs it links to say what the code
does."""

import os

import pytest
from conftest import ROOT


def _commands():
    text = (ROOT / "README.md").read_text()
    return [line for line in text.splitlines() if line.startswith("python3 -m venv .venv")]


def test_readme_has_the_two_set_up_commands():
    cmds = _commands()
    assert len(cmds) == 2
    assert "mmsqa demo" in cmds[0] and "pytest" in cmds[1]
    # lint, the formatter and the types are checked with the tests
    assert all(c in cmds[1] for c in ("ruff check .", "ruff format --check .", "mypy"))


def test_ci_runs_exactly_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert _commands()[1] in ci


REFERENCE = ROOT / "docs" / "reference.md"  #: what the README links to for the details


def _python_example() -> str:
    text = REFERENCE.read_text()
    section = text.split("## Python API", 1)[1]
    return section.split("```python\n", 1)[1].split("```", 1)[0]


@pytest.mark.slow
def test_the_python_example_runs(small_mission, tmp_path, capsys):
    """The reference's Python example, on the small simulated mission (for the demo's folder)."""
    import shutil

    demo = tmp_path / "mmsqa-demo"
    shutil.copytree(small_mission, demo, ignore=shutil.ignore_patterns("mmsqa-out"))
    code = _python_example()
    assert "mmsqa-demo" in code
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        exec(compile(code, "docs/reference.md", "exec"), {})
    finally:
        os.chdir(cwd)
    out = capsys.readouterr().out
    assert "tie planes, sigma0" in out and "S1" in out
    assert (demo / "api" / "report" / "report.html").is_file()
    assert len(list((demo / "api" / "corrected" / "lidar").glob("*.laz"))) == 8


def test_the_reference_lists_the_exit_codes_of_the_command_line():
    from mmsqa.cli.commands import EXIT_CODES

    text = REFERENCE.read_text()
    table = text.split("Exit codes:", 1)[1].split("\n\n", 1)[0]
    for code in EXIT_CODES:
        assert f" {code} " in table, code


def test_the_settings_reference_is_the_codes():
    """docs/settings.md is what ``python -m mmsqa.project.settings_doc`` writes: every key of every
    section, with its default and meaning, as the config declares them."""
    import dataclasses

    from mmsqa.planes.settings import PlanesConfig
    from mmsqa.project.settings_doc import settings_reference

    text = (ROOT / "docs" / "settings.md").read_text()
    assert text == settings_reference(), (
        "run: python -m mmsqa.project.settings_doc > docs/settings.md"
    )
    for f in dataclasses.fields(PlanesConfig):
        assert f"| `{f.name}` |" in text


def test_the_references_segment_table_shows_the_defaults_and_its_qa_table_real_keys():
    """The reference shows the [segment] table with its defaults: each value there is the
    config's (a default changed in the code and not in the docs fails here); its [qa] table (a
    project's tolerances, whose defaults are 0: not stated) has only keys that exist."""
    import dataclasses
    import re
    import tomllib

    from mmsqa.qa.settings import QaConfig
    from mmsqa.segmentation.settings import SegmentConfig

    text = REFERENCE.read_text()
    blocks = [tomllib.loads(b) for b in re.findall(r"```toml\n(.*?)```", text, re.S)]
    for name, cls in (("segment", SegmentConfig), ("qa", QaConfig)):
        shown = [b[name] for b in blocks if name in b and len(b) == 1]
        assert len(shown) == 1, f"one block with the [{name}] table alone"
        defaults = {f.name: getattr(cls(), f.name) for f in dataclasses.fields(cls)}
        assert len(shown[0]) >= 5
        for key, value in shown[0].items():
            assert key in defaults, f"[{name}] {key} is no setting"
            if name == "segment":
                assert value == defaults[key], f"docs: {key} = {value}, default {defaults[key]}"


def test_the_readme_says_what_it_does_and_links_every_doc():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) < 120, "the README keeps the set-up, what it does and links"
    for doc in ("docs/guide.md", "docs/settings.md", "docs/reference.md", "docs/precision.md"):
        assert f"]({doc})" in text and (ROOT / doc).is_file(), doc
