"""Judge a finished run again with other tolerances (``mmsqa report RUN_FOLDER``): the verdict
is a pure function of the run's ``summary.json`` and ``[qa]``, so nothing is computed again.
The summary's verdict and the report's verdict block are replaced (atomically), and the
tolerances used are recorded beside it."""

from __future__ import annotations

import json
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..io.atomic import atomic_write_text
from ..io.lock import output_lock
from ..io.serialize import write_json
from ..project.loader import from_mapping, to_mapping
from ..qa.settings import QaConfig
from ..qa.verdict import Verdict, judge, judge_strips
from .html import VERDICT_END, VERDICT_START, verdict_html

__all__ = ["judge_again"]


def _read(path: Path, what: str) -> str:
    if not path.is_file():
        raise InputError(
            path, f"no {what} here", "Give the output folder of a finished `mmsqa run`"
        )
    return path.read_text(encoding="utf-8")


def judge_again(folder: str | Path, changes: Mapping[str, Any] | None = None) -> Verdict:
    """The verdict on the run in ``folder`` (its output folder) with its recorded ``[qa]``
    tolerances, ``changes`` overriding some; written back into its report."""
    folder = Path(folder)
    _read(folder / "report" / "summary.json", "QA summary")  # before the lock makes a folder
    with output_lock(folder):
        return _judge_again(folder, changes)


def _judge_again(folder: Path, changes: Mapping[str, Any] | None) -> Verdict:
    report = folder / "report"
    summary_path, record_path, html_path = (
        report / "summary.json",
        report / "run.toml",
        report / "report.html",
    )
    try:
        summary = json.loads(_read(summary_path, "QA summary"))
        record = tomllib.loads(_read(record_path, "run record"))
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(
            summary_path.parent, f"a damaged run record ({exc})", "Run `mmsqa run` again"
        ) from exc
    recorded = record.get("config", {}).get("qa", {})
    qa = from_mapping(QaConfig, {**recorded, **(changes or {})}, "mmsqa report", "qa")
    # strips delivered without a trajectory have their own rules (mmsqa.qa.strips)
    verdict = (judge if summary.get("trajectory", True) else judge_strips)(summary, qa)
    summary["verdict"] = {**verdict.as_dict(), "qa": to_mapping(qa)}
    write_json(summary_path, summary)
    page = _read(html_path, "QA report")
    a, b = page.find(VERDICT_START), page.find(VERDICT_END)
    if a < 0 or b < a:
        raise InputError(
            html_path,
            "the report has no verdict block (written by an older mmsqa)",
            "Run `mmsqa run` again",
        )
    atomic_write_text(
        html_path, page[:a] + verdict_html(summary["verdict"]) + page[b + len(VERDICT_END) :]
    )
    return verdict
