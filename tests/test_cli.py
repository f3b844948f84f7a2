import subprocess
import sys

from mmsqa import __version__
from mmsqa.cli import main
from mmsqa.project.provenance import versions


def test_version_and_help(capsys):
    try:
        main(["--version"])
    except SystemExit as exc:
        assert exc.code == 0
    assert __version__ in capsys.readouterr().out
    try:
        main(["--help"])
    except SystemExit:
        pass
    out = capsys.readouterr().out
    assert "simulate" in out and "info" in out and "Typical use" in out


def test_no_command_prints_help(capsys):
    assert main([]) == 2
    assert "usage: mmsqa" in capsys.readouterr().out


def test_info_of_a_mission(small_mission, capsys):
    assert main(["info", str(small_mission)]) == 0
    out = capsys.readouterr().out
    assert "pass04_S2.laz" in out and "GPS week 2423" in out


def test_info_json(small_mission, capsys):
    import json

    assert main(["info", "--json", str(small_mission / "project.toml")]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["files"]) == 8


def test_errors_become_messages_and_exit_code_2(tmp_path, capsys):
    assert main(["info", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mmsqa: error: ") and "no project file here" in err


def test_versions_lists_the_libraries(capsys):
    v = versions()
    assert {"mmsqa", "laspy", "lazrs", "pyproj", "proj", "numpy"} <= set(v)
    assert main(["versions"]) == 0


def test_console_script_runs():
    r = subprocess.run(
        [sys.executable, "-m", "mmsqa.cli", "--version"], capture_output=True, text=True
    )
    assert r.returncode == 0 and __version__ in r.stdout


def test_a_memory_budget_that_holds_no_worker_is_an_error_before_any_work(
    small_mission, tmp_path, capsys
):
    from mmsqa.cli import main

    code = main(["planes", str(small_mission), "--out", str(tmp_path / "p"), "--memory", "1GB"])
    err = capsys.readouterr().err
    assert code == 2
    assert (
        "--memory: a memory budget of 1.00 GB holds no worker" in err
        and "Give at least that" in err
    )
    assert not (tmp_path / "p").exists()  # nothing was written


def test_an_output_path_that_is_a_file_is_a_message_not_a_traceback(
    small_mission, tmp_path, capsys
):
    """An OS error (here NotADirectoryError: the output folder given is a file) is said in one
    line naming the path, exit code 2."""
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")
    code = main(["segment", str(small_mission), "--out", str(blocker / "segments")])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert err.startswith("mmsqa: error: ") and "not-a-folder" in err and "Not a directory" in err


def test_a_truncated_corrections_file_is_an_input_error(tmp_path):
    import numpy as np
    import pytest

    from mmsqa.adjustment.corrections import Corrections
    from mmsqa.errors import InputError

    whole = tmp_path / "c.npz"
    np.savez_compressed(whole, format=np.array("mmsqa-corrections-2"), sensor=np.zeros((2, 8)))
    cut = tmp_path / "cut.npz"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    with pytest.raises(
        InputError, match=r"cut.npz: cannot read the corrections .*Give the corrections.npz"
    ):
        Corrections.load(cut)


def test_versions_lists_every_requirement(capsys):
    """Every library mmsqa's package metadata requires, with its version."""
    from importlib.metadata import requires

    from mmsqa.cli import main

    assert main(["versions"]) == 0
    out = capsys.readouterr().out
    listed = {line.split()[0] for line in out.splitlines()}
    wanted = {
        r.split(">")[0].split("[")[0].split(";")[0].strip()
        for r in requires("mmsqa")
        if "extra ==" not in r
    }
    assert wanted and wanted <= listed and {"mmsqa", "python", "proj", "lazrs"} <= listed
    assert "not installed" not in out
