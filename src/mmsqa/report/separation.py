"""The swath separation's outputs: GeoTIFFs in the project CRS, the statistics as CSV and in the
summary, and the report's figure (:mod:`mmsqa.qa.separation`)."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..io.serialize import write_csv
from ..project.mission import Mission
from ..qa.cells import CLASSES
from ..qa.separation import SeparationResult, write_geotiff
from ..qa.settings import SeparationConfig

__all__ = ["write_separation_outputs", "separation_figure", "separation_rows", "band_labels"]


def separation_rows(results: Sequence[SeparationResult]) -> list[dict[str, Any]]:
    """Per pair and surface, before and after side by side [m]."""
    by: dict[tuple[str, str, str], dict[str, Any]] = {}
    for r in results:
        for p in r.pairs:
            row = by.setdefault(
                (p.group, p.pair, p.surface),
                {"group": p.group, "pair": p.pair, "surface": p.surface},
            )
            row.update(
                {
                    f"cells_{r.when}": p.cells,
                    f"rms_{r.when}_m": p.rms,
                    f"mean_{r.when}_m": p.mean,
                    f"max_abs_{r.when}_m": p.max_abs,
                }
            )
    order = {"pass pair": 0, "sensor pair": 1}
    rows = sorted(
        by.values(), key=lambda r: (r["surface"] != "ground", order[r["group"]], r["pair"])
    )
    for row in rows:
        for w in ("before", "after"):
            for k in ("cells", "rms", "mean", "max_abs"):
                key = f"{k}_{w}" if k == "cells" else f"{k}_{w}_m"
                row.setdefault(key, 0 if k == "cells" else float("nan"))
    return rows


def write_separation_outputs(
    folder: Path, mission: Mission, results: Sequence[SeparationResult], cfg: SeparationConfig
) -> dict[str, Any]:
    """Write ``separation-<surface>-<when>.tif`` and ``separation.csv`` into ``folder``; return
    what the summary holds of them (empty without results)."""
    if not results:
        return {}
    wkt = mission.point_crs.crs.to_wkt()
    images = []
    for r in results:
        for surface in CLASSES:
            name = f"separation-{surface}-{r.when}.tif"
            write_geotiff(folder / name, r.images.images[surface], r.images, wkt)
            images.append(name)
    rows = separation_rows(results)
    write_csv(folder / "separation.csv", rows)
    return {
        "cell_m": cfg.cell,
        "max_rms_m": cfg.max_rms,
        "bands_m": list(cfg.bands),
        "pairs": rows,
        "images": images,
    }


def band_labels(bands: Sequence[float]) -> list[str]:
    edges = [0.0, *bands]
    labels = [f"{100 * a:g}–{100 * b:g} cm" for a, b in zip(edges[:-1], edges[1:], strict=True)]
    return [*labels, f"> {100 * bands[-1]:g} cm"]


def separation_figure(results: Sequence[SeparationResult], bands: Sequence[float]) -> bytes:
    """Ground and facades, before and after: the largest absolute separation per pixel in the
    colour bands, on the project CRS's easting and northing."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    # green for the nearest band to red beyond the last
    colours = [plt.get_cmap("RdYlGn_r")(v) for v in np.linspace(0.05, 0.95, len(bands) + 1)]
    cmap = ListedColormap(colours)
    norm = BoundaryNorm([0.0, *bands, np.inf], len(colours))
    fig, axes = plt.subplots(
        len(CLASSES),
        len(results),
        figsize=(11, 3.2 * len(CLASSES)),
        squeeze=False,
        sharex=True,
        sharey=True,
    )
    for col, r in enumerate(results):
        im = r.images
        h, w = im.images[CLASSES[0]].shape
        west, north, px = im.west, im.north, im.pixel
        # offsets from the images' south-west corner keep the tick labels short
        extent = (0.0, w * px, 0.0, h * px)
        for row, surface in enumerate(CLASSES):
            ax = axes[row][col]
            img = np.ma.masked_invalid(im.images[surface])
            ax.set_facecolor("#eeeeee")
            ax.imshow(img, cmap=cmap, norm=norm, extent=extent, interpolation="nearest")
            ax.set_title(f"{surface}, {r.when}", fontsize=10)
            ax.set_aspect("equal")
            if col == 0:
                ax.set_ylabel(f"north − {north - h * px:,.0f} [{im.unit}]", fontsize=8)
            if row == len(CLASSES) - 1:
                ax.set_xlabel(f"east − {west:,.0f} [{im.unit}]", fontsize=8)
            ax.tick_params(labelsize=7)
    handles = [
        Patch(color=c, label=lab) for c, lab in zip(colours, band_labels(bands), strict=True)
    ]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()
