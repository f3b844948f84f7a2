"""The settings reference (``docs/settings.md``), written from the config's own field docs, so
that it cannot drift from the code: ``python -m mmsqa.project.settings_doc > docs/settings.md`` (a test
keeps the file in step)."""

from __future__ import annotations

import dataclasses
import typing
from typing import Any

from ..io.serialize import toml_value
from .settings import ProjectConfig

__all__ = ["settings_reference"]


def _default(f: dataclasses.Field[Any]) -> str:
    if f.default is not dataclasses.MISSING:
        return "" if f.default is None else f"`{toml_value(f.default)}`"
    if f.default_factory is not dataclasses.MISSING:  # a table, described on its own
        return ""
    return "required"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _table(cls: Any, where: str, out: list[str], many: bool = False) -> None:
    hints = typing.get_type_hints(cls)
    doc = (cls.__doc__ or "").strip()
    heading = f"[[{where}]]" if many else f"[{where}]"
    out += [
        f"## `{heading}`",
        "",
        " ".join(doc.split()),
        "",
        "| key | default | meaning |",
        "|---|---|---|",
    ]
    nested = []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        inner = [a for a in typing.get_args(tp) if dataclasses.is_dataclass(a)]
        if dataclasses.is_dataclass(tp) or inner:
            nested.append((f.name, tp if dataclasses.is_dataclass(tp) else inner[0]))
            continue
        out.append(f"| `{f.name}` | {_cell(_default(f))} | {_cell(f.metadata.get('doc', ''))} |")
    out.append("")
    for name, sub in nested:
        _table(sub, f"{where}.{name}", out)


def settings_reference() -> str:
    """Every section of a project file, every key with its default and meaning (units in
    brackets), in the order of ``mmsqa.project.settings``."""
    hints = typing.get_type_hints(ProjectConfig)
    out = [
        "# Settings reference",
        "",
        "Every key a project file (`project.toml`) may hold, with its default and meaning; units in "
        "brackets. Unknown keys are errors. Written from the code's own documentation by "
        "`python -m mmsqa.project.settings_doc`.",
        "",
    ]
    for f in dataclasses.fields(ProjectConfig):
        tp = hints[f.name]
        args = [a for a in typing.get_args(tp) if dataclasses.is_dataclass(a)]
        cls = tp if dataclasses.is_dataclass(tp) else args[0]
        _table(cls, f.name, out, many=typing.get_origin(tp) is tuple)
    return "\n".join(out).rstrip() + "\n"


if __name__ == "__main__":
    print(settings_reference(), end="")
