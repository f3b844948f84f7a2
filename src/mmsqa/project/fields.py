"""A setting's field: its default and the sentence that documents it (the docs, the project file's
template and the error messages read it)."""

from __future__ import annotations

from dataclasses import field
from typing import Any

__all__ = ["documented"]


def documented(text: str, **kw: Any) -> Any:
    return field(metadata={"doc": text}, **kw)
