"""What produced a result: software versions and the moment, written next to every result."""

from __future__ import annotations

import datetime as dt
import platform
import re
import sys
from importlib.metadata import PackageNotFoundError, requires, version
from pathlib import Path

from .. import __version__
from ..io.serialize import write_toml
from .loader import to_mapping

__all__ = ["versions", "provenance"]

#: what the results depend on besides the declared requirements (laspy's LAZ backend)
_ALSO = ("lazrs",)
#: the optional ones that change where a run goes, listed when installed
_OPTIONAL = ("dask", "distributed")


def _requirements() -> list[str]:
    """The names of mmsqa's own requirements (its package metadata), in their order."""
    try:
        reqs = requires("mmsqa") or []
    except PackageNotFoundError:  # run from a source tree that is not installed
        reqs = []
    names = [re.match(r"[A-Za-z0-9_.\-]+", r).group(0) for r in reqs if "extra ==" not in r]  # type: ignore[union-attr]
    return list(dict.fromkeys(names + list(_ALSO)))


def versions() -> dict[str, str]:
    """Versions of mmsqa, Python, PROJ and every library it requires (from its package
    metadata), and the optional ones that are installed."""
    import pyproj

    out = {"mmsqa": __version__, "python": platform.python_version()}
    for pkg in _requirements():
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    for pkg in _OPTIONAL:
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            pass
    out["proj"] = pyproj.proj_version_str
    return out


def provenance() -> dict[str, object]:
    """Versions plus when, where and with which command line a result was made."""
    return {
        "created_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "command": " ".join(sys.argv),
        "platform": platform.platform(),
        "versions": versions(),
    }


def write_record(path: str | Path, config: object, **extra: object) -> None:
    """Write the effective config of a stage, its provenance and ``extra`` as TOML, atomically."""

    write_toml(path, {"config": to_mapping(config), "provenance": provenance(), **extra})
