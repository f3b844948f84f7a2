"""The figures of the QA report, after the paper's Figures 2-6. Each function draws one figure
and returns it as PNG bytes (the report embeds them; nothing is fetched from a network)."""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..adjustment.check import Separation, signed_separation
from ..adjustment.corrections import Corrections
from ..adjustment.result import AdjustmentResult
from ..project.mission import Mission
from ..segmentation.segments import Segmentation

__all__ = [
    "position_corrections",
    "separation_over_time",
    "separation_histograms",
    "pass_pairs",
    "residual_map",
    "residual_figure",
]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    _plt().close(fig)
    return buf.getvalue()


def position_corrections(corrections: Corrections, segmentation: Segmentation) -> bytes:
    """Figure 4: the estimated position corrections [cm] over time, one panel per laser-on
    interval, with the segment boundaries and the one-sigma band."""
    plt = _plt()
    n = len(segmentation.intervals)
    fig, axes = plt.subplots(n, 1, figsize=(11, 2.3 * n + 0.6), squeeze=False)
    t0 = segmentation.intervals[0][0]
    for k, (a, b) in enumerate(segmentation.intervals):
        ax = axes[k, 0]
        t = np.linspace(a, b, max(int((b - a) * 10), 20))
        dp, sd = corrections.position_at(t), corrections.position_std_at(t)
        for i, (name, colour) in enumerate(
            (("east", "tab:blue"), ("north", "tab:green"), ("up", "tab:red"))
        ):
            ax.plot(t - t0, 100 * dp[:, i], color=colour, label=name)
            ax.fill_between(
                t - t0,
                100 * (dp[:, i] - sd[:, i]),
                100 * (dp[:, i] + sd[:, i]),
                color=colour,
                alpha=0.15,
            )
        for s in segmentation.segments:
            if s.interval == k + 1:
                ax.axvline(s.start - t0, color="grey", lw=0.6, ls=":")
        ax.axvline(b - t0, color="grey", lw=0.6, ls=":")
        ax.set_ylabel("correction [cm]")
        ax.set_title(f"laser-on interval {k + 1}", loc="left", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(ncol=3, fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel(
        f"time [s] since {t0:.1f} s (GPS seconds of week); dotted: segment boundaries"
    )
    fig.suptitle("Estimated trajectory position corrections (band: one standard deviation)")
    fig.tight_layout()
    return _png(fig)


def separation_over_time(seps: Sequence[Separation]) -> bytes:
    """Figure 5: the separation between lidar data and control [cm] at the time of each look,
    before and after (planes: signed along the normal; targets: the 3-D distance). Looks left out
    of the statistics (outliers, another surface) are not drawn; the report lists them."""
    plt = _plt()
    seps = [s for s in seps if not s.excluded]
    fig, axes = plt.subplots(2, 1, figsize=(11, 6), sharex=True, sharey=True)
    t0 = min(s.time for s in seps)
    for ax, when in zip(axes, ("before", "after"), strict=True):
        for role, marker, colour in (("control", "o", "tab:blue"), ("check", "^", "tab:orange")):
            sel = [s for s in seps if s.role == role]
            if sel:
                ax.scatter(
                    [s.time - t0 for s in sel],
                    [100 * signed_separation(s, when) for s in sel],
                    s=14,
                    marker=marker,
                    color=colour,
                    label=f"{role} points",
                )
        ax.axhline(0, color="black", lw=0.6)
        ax.set_ylabel("separation [cm]")
        ax.set_title(f"{when} the adjustment", loc="left", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel(f"time [s] since {t0:.1f} s")
    fig.suptitle("Separation between the lidar data and the control over time")
    fig.tight_layout()
    return _png(fig)


def separation_histograms(seps: Sequence[Separation]) -> bytes:
    """Figure 6: histograms of the separation [cm], before and after, with RMS, mean, extremes."""
    plt = _plt()
    seps = [s for s in seps if not s.excluded]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    for ax, when in zip(axes, ("before", "after"), strict=True):
        v = 100 * np.array([signed_separation(s, when) for s in seps])
        lim = max(
            2.0,
            float(
                np.nanmax(np.abs(100 * np.array([signed_separation(s, "before") for s in seps])))
            ),
        )
        ax.hist(v, bins=np.linspace(-lim, lim, 41), color="tab:blue" if when == "after" else "grey")
        ax.set_title(
            f"{when}: RMS {np.sqrt(np.mean(v**2)):.1f} cm, mean {v.mean():+.1f} cm, "
            f"min {v.min():+.1f}, max {v.max():+.1f} cm",
            fontsize=9,
            loc="left",
        )
        ax.set_xlabel("separation [cm]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("looks (pass, sensor)")
    fig.suptitle("Separation between the lidar data and the control and check points")
    fig.tight_layout()
    return _png(fig)


def pass_pairs(rows: list[dict[str, Any]]) -> bytes:
    """Pass-to-pass and sensor-to-sensor disagreement on the tie planes [mm], before and after."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(11, 3.8))
    labels = [f"{r['group'].split()[0]} {r['pair']}" for r in rows]
    x = np.arange(len(rows))
    ax.bar(x - 0.2, [1000 * r["rms_before_m"] for r in rows], 0.4, color="grey", label="before")
    ax.bar(x + 0.2, [1000 * r["rms_after_m"] for r in rows], 0.4, color="tab:blue", label="after")
    ax.set_xticks(x, labels, rotation=45, ha="right", fontsize=8)
    ax.set_ylabel("RMS disagreement [mm]")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    ax.set_title("Disagreement between passes and sensors on the tie planes", loc="left")
    fig.tight_layout()
    return _png(fig)


def residual_map(result: AdjustmentResult, mission: Mission) -> bytes:
    """The corridor on the project's map: the trajectory, the tie planes coloured by their
    residual after the adjustment, the control (triangles) and check points (squares) by their
    separation after, labelled with their ids, and a scale bar."""
    return _png(residual_figure(result, mission))


def residual_figure(result: AdjustmentResult, mission: Mission) -> Any:
    """The figure of :func:`residual_map` (for tests that read its labels)."""
    from matplotlib.colors import Normalize
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    plt = _plt()
    frame, crs = mission.frame, mission.point_crs

    def on_map(local: NDArray[np.float64]) -> NDArray[np.float64]:
        return crs.from_ecef(frame.to_ecef(local))[:, :2] if len(local) else np.zeros((0, 2))

    traj = mission.local_trajectory
    step = max(1, len(traj.time) // 4000)
    path = on_map(traj.position[::step])
    origin = np.floor(path.min(axis=0) / 100.0) * 100.0 if len(path) else np.zeros(2)
    xy = path - origin
    # as tall as the corridor needs at this width (equal axes)
    aspect = float(np.ptp(xy[:, 1]) / max(np.ptp(xy[:, 0]), 1.0)) if len(xy) else 0.6
    fig, ax = plt.subplots(figsize=(11, float(np.clip(8.5 * aspect + 1.8, 3.5, 9.0))))
    ax.plot(xy[:, 0], xy[:, 1], color="0.6", lw=0.8, label="trajectory", zorder=1)
    centroids, res = [], []
    for p in result.tie_planes:
        if p.after is not None:
            centroids.append(p.after.centroid)
            res.append(1000 * np.sqrt(np.mean(p.after.residual**2)))
    cent = on_map(np.array(centroids).reshape(-1, 3)) - origin
    top = max(5.0, float(np.percentile(res, 95))) if res else 5.0
    sc = ax.scatter(
        cent[:, 0],
        cent[:, 1],
        c=res,
        s=8,
        cmap="viridis",
        norm=Normalize(0, top),
        zorder=2,
        label="tie planes",
    )
    fig.colorbar(sc, ax=ax, label="tie plane residual RMS after [mm]", shrink=0.5, pad=0.01)
    seps = result.separations
    if seps:
        by: dict[int, list[float]] = {}
        role: dict[int, str] = {}
        name: dict[int, str] = {}
        for s in seps:
            by.setdefault(s.control, []).append(float(np.linalg.norm(s.after)))
            role[s.control], name[s.control] = s.role, s.id
        ids = sorted(by)
        v = np.array([100 * np.sqrt(np.mean(np.square(by[c]))) for c in ids])
        pts = on_map(result.data.control_local[ids]) - origin
        norm = Normalize(0, max(2.0, float(v.max())))
        for r, marker in (("control", "^"), ("check", "s")):
            sel = np.array([role[c] == r for c in ids])
            if sel.any():
                sc2 = ax.scatter(
                    pts[sel, 0],
                    pts[sel, 1],
                    c=v[sel],
                    s=55,
                    marker=marker,
                    cmap="magma_r",
                    norm=norm,
                    edgecolor="black",
                    zorder=3,
                    label=f"{r} points",
                )
        for c, (x, y) in zip(ids, pts, strict=True):
            ax.annotate(name[c], (x, y), xytext=(3, 3), textcoords="offset points", fontsize=6)
        fig.colorbar(
            sc2, ax=ax, label="control / check separation after [cm]", shrink=0.5, pad=0.01
        )
    span = float(np.ptp(xy[:, 0])) if len(xy) else 100.0
    bar = 10 ** np.floor(np.log10(max(span / 5, 1.0)))
    ax.add_artist(
        AnchoredSizeBar(
            ax.transData,
            bar,
            f"{bar:g} {crs.crs.axis_info[0].unit_name}",
            "lower right",
            frameon=False,
            size_vertical=bar / 50,
        )
    )
    ax.set_aspect("equal")
    ax.set_xlabel(f"east − {origin[0]:,.0f} ({crs.crs.name})")
    ax.set_ylabel(f"north − {origin[1]:,.0f}")
    ax.set_title("Tie planes and control by residual after the adjustment", loc="left")
    ax.legend(loc="upper left", fontsize=8, frameon=False)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig
