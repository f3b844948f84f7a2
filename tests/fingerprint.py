"""Fingerprints of a run's outputs, to prove that a refactor left them as they were.

``fingerprint(folder)`` reads a run's output folder (``mmsqa run``): the corrected LAZ files'
coordinates, ``corrections.npz`` and the numbers of ``summary.json`` (without provenance and
without paths). Two fingerprints compare bit for bit by their hashes on the same machine, and to
a tight tolerance by their numbers elsewhere (BLAS kernels differ between machines).

    python tests/fingerprint.py RUN_FOLDER                 # print it as JSON
    python tests/fingerprint.py RUN_FOLDER --against FILE  # compare with a saved one
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import laspy
import numpy as np

#: summary.json keys that describe the run, not its results
VOLATILE = ("provenance", "corrected_files", "inputs", "verdict_text")


def _hash(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def _numbers(v: object, prefix: str = "") -> dict[str, float]:
    """Every number in a JSON document, by its path."""
    out: dict[str, float] = {}
    if isinstance(v, dict):
        for k, x in v.items():
            out.update(_numbers(x, f"{prefix}/{k}"))
    elif isinstance(v, list):
        for i, x in enumerate(v):
            out.update(_numbers(x, f"{prefix}/{i}"))
    elif isinstance(v, bool):
        out[prefix] = float(v)
    elif isinstance(v, int | float):
        out[prefix] = float(v)
    elif v is None:
        out[prefix] = float("nan")
    return out


def fingerprint(folder: Path) -> dict:
    folder = Path(folder)
    files = {}
    for path in sorted((folder / "corrected" / "lidar").glob("*.la[sz]")):
        las = laspy.read(path)
        xyz = np.column_stack([np.asarray(las.X), np.asarray(las.Y), np.asarray(las.Z)])
        files[path.name] = {
            "hash": _hash(xyz),
            "sum": [int(s) for s in xyz.sum(axis=0)],
            "points": len(xyz),
        }
    with np.load(folder / "adjust" / "corrections.npz") as z:
        corr = {k: z[k] for k in ("sensor", "sensor_std", "position", "attitude", "position_band")}
    summary = json.loads((folder / "report" / "summary.json").read_text())
    for key in VOLATILE:
        summary.pop(key, None)
    return {
        "files": files,
        "corrections": {
            k: {"hash": _hash(v), "values": v.ravel().tolist()} for k, v in corr.items()
        },
        "summary": _numbers(summary),
    }


def differences(a: dict, b: dict, rtol: float = 1e-6, atol: float = 1e-9) -> list[str]:
    """What differs between fingerprint ``a`` and the reference ``b`` beyond the tolerance
    (coordinate sums by a thousandth of a grid unit per point); numbers that ``a`` adds to the
    summary are not differences (:func:`additions`)."""
    out = []
    if set(a["files"]) != set(b["files"]):
        out.append(f"files {sorted(a['files'])} != {sorted(b['files'])}")
    for name in set(a["files"]) & set(b["files"]):
        fa, fb = a["files"][name], b["files"][name]
        if fa["points"] != fb["points"]:
            out.append(f"{name}: {fa['points']} != {fb['points']} points")
        elif any(
            abs(x - y) > 0.001 * fa["points"] for x, y in zip(fa["sum"], fb["sum"], strict=True)
        ):
            out.append(f"{name}: coordinate sums {fa['sum']} != {fb['sum']}")
    for k in a["corrections"]:
        va = np.array(a["corrections"][k]["values"])
        vb = np.array(b["corrections"].get(k, {}).get("values", []))
        if va.shape != vb.shape or not np.allclose(va, vb, rtol=rtol, atol=atol, equal_nan=True):
            out.append(f"corrections {k} differ")
    for k in sorted(b["summary"]):
        x, y = a["summary"].get(k), b["summary"][k]
        if x is None:
            out.append(f"summary {k}: {x} != {y}")
        elif not (np.isnan(x) and np.isnan(y)) and not np.isclose(x, y, rtol=rtol, atol=atol):
            out.append(f"summary {k}: {x} != {y}")
    return out


def additions(a: dict, b: dict) -> list[str]:
    """Summary numbers in ``a`` that the reference ``b`` does not have."""
    return sorted(set(a["summary"]) - set(b["summary"]))


def identical(a: dict, b: dict) -> list[str]:
    """What differs bit for bit (hashes and exact numbers) from the reference ``b``."""
    out = [f"{n}: coordinates differ" for n in a["files"] if a["files"][n] != b["files"].get(n)]
    out += [
        f"corrections {k} differ"
        for k in a["corrections"]
        if a["corrections"][k]["hash"] != b["corrections"].get(k, {}).get("hash")
    ]
    out += [
        f"summary {k}"
        for k in sorted(b["summary"])
        if repr(a["summary"].get(k)) != repr(b["summary"][k])
    ]
    return out


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("folder", type=Path)
    p.add_argument("--against", type=Path)
    args = p.parse_args()
    fp = fingerprint(args.folder)
    if args.against is None:
        print(json.dumps(fp, indent=1))
        return 0
    ref = json.loads(args.against.read_text())
    exact = identical(fp, ref)
    close = differences(fp, ref)
    print("bit for bit:", "identical" if not exact else f"{len(exact)} differences: {exact[:20]}")
    print("within tolerance:", "yes" if not close else f"no: {close[:20]}")
    print("added:", ", ".join(additions(fp, ref)) or "nothing")
    return 1 if close else 0


if __name__ == "__main__":
    sys.exit(main())
