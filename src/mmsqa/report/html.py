"""The report's HTML parts: its style sheet, the verdict box, tables, numbers and images as the
report shows them, the figures' places in the page, and the sections that are tables of the
summary (noise and rounds, the swath separation)."""

from __future__ import annotations

import base64
import html
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..qa.separation import SeparationResult
from .separation import band_labels, separation_figure

if TYPE_CHECKING:  # the stages' results; the report module is below the stages
    pass
from typing import TYPE_CHECKING

from ..qa.verdict import Verdict

__all__ = ["CSS", "PRECISION_CAVEAT", "VERDICT_END", "VERDICT_START", "verdict_html"]


#: the verdict's block in report.html, replaced when a run is judged again (``mmsqa report``)
VERDICT_START, VERDICT_END = "<!-- verdict -->", "<!-- /verdict -->"


#: what the calibration's standard deviations assume, and how far they held on simulated
#: missions with known truth (docs/precision.md: benchmarks/monte_carlo.py)
PRECISION_CAVEAT = (
    "What these standard deviations assume (docs/precision.md): tie points independent (or as "
    "the variance components say; where the residuals, taken in 10 s blocks, show otherwise, the "
    "calibration's are widened to what they show), the control's survey sigmas, the accuracy "
    "file's RMS as the trajectory's prior, and a trajectory error that the quadratic pieces "
    "between segment boundaries can follow. On 20 simulated missions with known truth the errors "
    "divided by them had an RMS of 0.90 for the boresight and 0.82 for the lever arms; on 160 "
    "with seven trajectory error processes the model does not assume, at most 2.7 for the lever "
    "arms (up to 6.8 before the widening): a trajectory offset per pass can pass for a common "
    "along-track lever arm. Where the accuracy file understates the trajectory's errors they are "
    "too small: the pass-to-pass residuals and the check points show it."
)


CSS = """
body { font-family: sans-serif; margin: 2em auto; max-width: 1150px; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
td, th { border: 1px solid #ccc; padding: 3px 8px; text-align: right; }
th { background: #f2f2f2; } td.l, th.l { text-align: left; }
img { max-width: 100%; display: block; margin: 0.6em 0; }
.warn { background: #fff4e0; border-left: 4px solid #f0a000; padding: 0.4em 0.8em; margin: 0.3em 0; }
.ok { background: #e8f6e8; border-left: 4px solid #2a2; padding: 0.4em 0.8em; }
.verdict { padding: 0.8em 1.2em; margin: 0 0 1em 0; border-radius: 4px; color: #111; }
.verdict h2 { margin: 0 0 0.4em 0; border: none; font-size: 1.35em; }
.verdict.green { background: #dff3df; border-left: 10px solid #1a8a1a; }
.verdict.amber { background: #fff0cc; border-left: 10px solid #e09000; }
.verdict.red { background: #fbdcdc; border-left: 10px solid #c01010; }
.verdict li { margin: 0.2em 0; }
/* printed (to PDF): a heading stays with what follows it, figures and table rows are not cut */
@media print {
  body { margin: 0; max-width: none; font-size: 10pt; }
  .keep { break-inside: avoid; page-break-inside: avoid; }
  h1, h2, h3 { break-after: avoid; page-break-after: avoid; }
  img { break-inside: avoid; page-break-inside: avoid; max-height: 70vh; width: auto; }
  tr { break-inside: avoid; page-break-inside: avoid; }
  #figures-check { display: none; }
}
"""


def _img(png: bytes, alt: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return f'<img class="figure" alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _fmt(v: object, unit: float = 1.0, digits: int = 1) -> str:
    if isinstance(v, (float, np.floating)):
        return "–" if not np.isfinite(v) else f"{v * unit:.{digits}f}"
    return html.escape(str(v))


def _table(rows: Sequence[Sequence[object]], head: list[str]) -> str:
    out = [
        "<table><tr>"
        + "".join(
            f'<th class="{"l" if i == 0 else ""}">{html.escape(h)}</th>' for i, h in enumerate(head)
        )
        + "</tr>"
    ]
    for r in rows:
        out.append(
            "<tr>"
            + "".join(f'<td class="{"l" if i == 0 else ""}">{c}</td>' for i, c in enumerate(r))
            + "</tr>"
        )
    return "\n".join(out) + "</table>"


def verdict_html(verdict: dict[str, Any]) -> str:
    """The verdict block: the status and every reason, between the markers."""

    v = Verdict.from_dict(verdict)
    items = "".join(
        f"<li><b>{html.escape(r.severity)}</b> ({html.escape(r.kind)}): {html.escape(r.text)}</li>"
        for r in v.reasons
    )
    body = (
        f"<ul>{items}</ul>"
        if items
        else "<p>Every stated tolerance is met, with enough check points.</p>"
    )
    return (
        f"{VERDICT_START}<div id='verdict' class='verdict {v.status}'><h2>QA verdict: "
        f"{html.escape(v.headline())}</h2>{body}</div>{VERDICT_END}"
    )


class _Figures:
    """The report's figures, drawn once the page around them is laid out (side by side on
    forked processes): :meth:`add` leaves a mark in the page, :meth:`put` the images there."""

    def __init__(self) -> None:
        self.draws: list[Callable[[], Any]] = []  # each gives PNG bytes
        self.alts: list[str] = []

    def add(self, draw: Callable[[], bytes], alt: str) -> str:
        self.draws.append(draw)
        self.alts.append(alt)
        return f"\0figure {len(self.draws) - 1}\0"

    def put(self, page: str, drawn: Sequence[Any]) -> str:
        for k, (png, alt) in enumerate(zip(drawn, self.alts, strict=True)):
            page = page.replace(f"\0figure {k}\0", _img(png, alt))
        return page


class _Drawn(_Figures):
    """Figures drawn where the page asks for them (a page laid out alone)."""

    def add(self, draw: Callable[[], bytes], alt: str) -> str:
        return _img(draw(), alt)


def _finite(v: Any) -> bool:
    """A number that summary.json holds (NaN is written as null)."""
    return v is not None and bool(np.isfinite(v))


def _noise_and_rounds(summary: dict[str, Any]) -> list[str]:
    """What each sensor's data measured, the thresholds that followed, and the rounds run."""
    parts = []
    if summary["noise"]:
        parts.append("<h2>Sensor noise and the thresholds it gave</h2>")
        parts.append(
            "<p>Measured on cells sampled across every file, on the geometry of the last round; each "
            "threshold is its setting or a multiple of the noise, whichever is larger "
            "(<code>mmsqa.planes.noise</code>).</p>"
        )
        parts.append(
            _table(
                [
                    [
                        html.escape(r["sensor"]),
                        _fmt(r["noise_m"], 1000, 1) + ("" if r["measured"] else " (given)"),
                        f"{r['cells']:,}",
                        _fmt(r["cell_thickness"], 1000, 1),
                        _fmt(r["max_thickness"], 1000, 1),
                        _fmt(r["region_distance"], 1000, 1),
                        _fmt(r["control_inlier"], 1000, 1),
                        f"{r['max_angle']:.2f}",
                        f"{r['match_consistency']:.2f}",
                    ]
                    for r in summary["noise"]
                ],
                [
                    "sensor",
                    "noise [mm]",
                    "cells",
                    "cell thickness [mm]",
                    "patch thickness [mm]",
                    "region distance [mm]",
                    "control inlier [mm]",
                    "max angle [deg]",
                    "match consistency [deg]",
                ],
            )
        )
    if summary["rounds"]:
        # a few tall rows: kept on one page with their heading (Chromium leaves a heading
        # stranded above a row that does not fit, break-after notwithstanding)
        parts.append("<div class='keep'><h2>Rounds: coarse to fine</h2>")
        rows = []
        for r in summary["rounds"]:
            est = "; ".join(
                f"{html.escape(s)}: boresight [{', '.join(f'{v:+.3f}' for v in e['boresight_deg'])}] deg, "
                f"lever arm [{', '.join(f'{1000 * v:+.0f}' for v in e['lever_arm_m'])}] mm"
                for s, e in r["estimates"].items()
            )
            noise = ", ".join(f"{html.escape(s)} {1000 * v:.1f} mm" for s, v in r["noise"].items())
            rows.append(
                [
                    r["number"],
                    r["kind"],
                    html.escape(r["why"]),
                    r["tie_planes"],
                    noise,
                    f"{r['priors']['boresight_sigma']:.3g} deg, {1000 * r['priors']['lever_arm_sigma']:.0f} mm",
                    est,
                ]
            )
        parts.append(
            _table(
                rows,
                [
                    "round",
                    "kind",
                    "why",
                    "tie planes",
                    "noise",
                    "boresight, lever-arm prior",
                    "calibration corrections",
                ],
            )
            + "</div>"
        )
    return parts


def _swath_section(
    swath: dict[str, Any], results: Sequence[SeparationResult], figs: _Figures
) -> list[str]:
    """The swath separation: the images in their bands and the RMS per pair and surface."""
    if not swath:
        return []
    parts = [
        "<h2>Swath separation on smooth surfaces</h2>",
        f"<p>Where two passes (or two sensors of one pass) both see a smooth surface in a "
        f"{swath['cell_m']:g} m cell (points within {1000 * swath['max_rms_m']:g} mm RMS of their plane: "
        "vegetation, edges and corners are left out), the distance between their planes along the normal; "
        "on the ground that is the height difference whose RMS is the USGS RMSDz. Each pixel shows the "
        "largest over every pair, in the bands "
        f"{', '.join(band_labels(swath['bands_m']))}. GeoTIFFs in the project CRS: "
        f"{', '.join(f'<code>{n}</code>' for n in swath['images'])}.</p>",
    ]
    if results:
        parts.append(
            figs.add(lambda: separation_figure(results, swath["bands_m"]), "swath separation")
        )
    if any(r.when == "after" for r in results) or not results:
        parts.append(
            _table(
                [
                    [
                        f"{r['group']} {r['pair']}",
                        r["surface"],
                        r["cells_before"],
                        _fmt(r["rms_before_m"], 1000),
                        r["cells_after"],
                        _fmt(r["rms_after_m"], 1000),
                        _fmt(r["max_abs_after_m"], 1000),
                    ]
                    for r in swath["pairs"]
                ],
                [
                    "pair",
                    "surface",
                    "cells before",
                    "RMS before [mm]",
                    "cells after",
                    "RMS after [mm]",
                    "largest after [mm]",
                ],
            )
        )
    else:  # as delivered only
        parts.append(
            _table(
                [
                    [
                        f"{r['group']} {r['pair']}",
                        r["surface"],
                        r["cells_before"],
                        _fmt(r["rms_before_m"], 1000),
                        _fmt(r["mean_before_m"], 1000),
                        _fmt(r["max_abs_before_m"], 1000),
                    ]
                    for r in swath["pairs"]
                ],
                ["pair", "surface", "cells", "RMS [mm]", "mean [mm]", "largest [mm]"],
            )
        )
    return parts


def _kept_with_headings(parts: list[str]) -> list[str]:
    """Every heading in one block with what follows it (its paragraph, and the figure or table
    after that), which print keeps on one page: no page ends with a heading."""
    out: list[str] = []
    i = 0
    while i < len(parts):
        if parts[i].startswith(("<h2>", "<h3>")):
            group = [parts[i]]
            i += 1
            while (
                i < len(parts)
                and len(group) < 3
                and not parts[i].startswith(("<h2>", "<h3>", "</body>"))
            ):
                group.append(parts[i])
                if not parts[i].startswith("<p"):  # a figure or a table ends the block
                    i += 1
                    break
                i += 1
            out.append("<div class='keep'>" + "".join(group) + "</div>")
        else:
            out.append(parts[i])
            i += 1
    return out
