"""What produced a result: software versions and the moment, written next to every result."""

from __future__ import annotations

import datetime as dt
import platform
import sys
from importlib.metadata import PackageNotFoundError, version

from . import __version__

__all__ = ["versions", "provenance"]

_PACKAGES = ("numpy", "scipy", "laspy", "lazrs", "pyproj", "matplotlib", "tomli-w", "tqdm")


def versions() -> dict[str, str]:
    """Versions of mmsqa, Python, PROJ and the libraries results depend on."""
    import pyproj

    out = {"mmsqa": __version__, "python": platform.python_version()}
    for pkg in _PACKAGES:
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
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


def write_record(path, config: object, **extra: object) -> None:
    """Write the effective config of a stage, its provenance and ``extra`` as TOML, atomically."""
    import tomli_w

    from .config import to_mapping
    from .io.atomic import atomic_write_text

    def plain(v: object) -> object:
        if isinstance(v, dict):
            return {str(k): plain(x) for k, x in v.items() if x is not None}
        if isinstance(v, list | tuple):
            return [plain(x) for x in v if x is not None]
        return str(v) if not isinstance(v, int | float | str | bool) else v

    doc = {"config": plain(to_mapping(config)), "provenance": plain(provenance())}
    doc.update({k: plain(v) for k, v in extra.items()})
    atomic_write_text(path, tomli_w.dumps(doc))
