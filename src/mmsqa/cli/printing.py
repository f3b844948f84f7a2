"""What the command line prints after a stage: the sensors' corrections, the verdict, a run's
summary, the strips' QA."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..adjustment.result import SensorEstimate
    from ..pipeline import RunResult
    from ..qa.strips import StripsResult
    from ..qa.verdict import Verdict

__all__: list[str] = []


def _print_sensors(estimates: dict[str, SensorEstimate]) -> None:
    for name, e in estimates.items():
        bs = ", ".join(f"{x:+.4f}" for x in e.boresight_deg)
        la = ", ".join(f"{x * 1000:+.1f}" for x in e.lever_arm_m)
        late = f", latency {1000 * e.latency_s:+.2f} ms" if e.latency_std_s else ""
        held = f" ({', '.join(e.held)}: common part held)" if e.held else ""
        print(f"  {name}: boresight [{bs}] deg, lever arm [{la}] mm{held}{late}")


def _print_verdict(verdict: Verdict) -> None:
    print(f"QA verdict: {verdict.headline()}")
    for r in verdict.reasons:
        print(f"  - {r.severity} ({r.kind}): {r.text}")


def _print_run(result: RunResult) -> None:
    s = result.summary
    _print_verdict(s.verdict)
    a = s.adjustment
    print(
        f"adjustment: {'converged' if a.converged else 'did NOT converge'} in {a.iterations} iterations, "
        f"sigma0 {a.sigma0:.3f}, {a.tie_planes} tie planes"
    )
    if a.point_sigma_estimated_m == a.point_sigma_estimated_m:  # estimated (not NaN)
        print(
            f"  variance components: tie point {1000 * a.point_sigma_estimated_m:.2f} mm, shared by a patch "
            f"{1000 * a.patch_sigma_estimated_m:.2f} mm"
        )
    if a.attitude:
        print(f"  trajectory attitude: {a.attitude}")
    for r in s.rounds:
        if len(s.rounds) > 1:
            print(f"  round {r['number']} ({r['kind']}, {r['tie_planes']} tie planes): {r['why']}")
    for role in ("control", "check"):
        st = s.separations[role]
        if st["looks"]:
            print(
                f"  {role} points: RMS separation {st['rms_before'] * 100:.1f} cm before -> {st['rms_after'] * 100:.1f} cm after "
                f"({int(st['looks'])} looks)"
            )
    c = s.accuracy["after"]
    if c["points"]:
        print(
            f"  check points (ASPRS Edition 2, {int(c['points'])} points): RMSE_H {c['rmse_h'] * 100:.1f} cm, "
            f"RMSE_V {c['rmse_v'] * 100:.1f} cm (measured {c['rmse_h_measured'] * 100:.1f} and "
            f"{c['rmse_v_measured'] * 100:.1f} cm, with the survey's own accuracy)"
        )
    for surface in ("ground", "facade"):
        rows = [
            r
            for r in s.swath_separation.get("pairs", [])
            if r["surface"] == surface and r["cells_before"]
        ]
        if rows:
            worst = max(rows, key=lambda r: r["rms_before_m"])
            after = max((r["rms_after_m"] for r in rows if r["cells_after"]), default=float("nan"))
            print(
                f"  swath separation on smooth {surface}: largest RMS {worst['rms_before_m'] * 1000:.1f} mm before "
                f"({worst['group']} {worst['pair']}), {after * 1000:.1f} mm after"
            )
    _print_sensors(s.sensors)
    if result.applied is None:
        print(
            "  no corrected files: the run is untrustworthy (see the verdict; --force writes them all the same)"
        )
    else:
        print(
            f"  corrected {result.applied.points:,} points in {len(result.applied.files)} files, the trajectory "
            "and the calibration"
        )
    if result.seconds:
        from ..pipeline import describe_seconds

        print(f"  time: {describe_seconds(result.seconds, result.tie_planes.points)}")
    print(f"report: {result.folder / 'report' / 'report.html'}")


def _print_strips(result: StripsResult) -> None:
    s = result.summary
    _print_verdict(result.verdict)
    rows = s["swath_separation"].get("pairs", [])
    for surface in ("ground", "facade"):
        mine = [r for r in rows if r["surface"] == surface]
        if mine:
            worst = max(mine, key=lambda r: r["rms_before_m"])
            print(
                f"  swath separation on smooth {surface}: {len(mine)} pairs, largest RMS {worst['rms_before_m'] * 1000:.1f} mm "
                f"({worst['group']} {worst['pair']}, {worst['cells_before']} cells)"
            )
    c = s["accuracy"]["delivered"]
    print(
        f"  check points as delivered: {int(c['points'])} located in {int(c['looks'])} looks"
        + (
            f", RMSE_H {c['rmse_h'] * 100:.1f} cm, RMSE_V {c['rmse_v'] * 100:.1f} cm"
            if c["points"]
            else ""
        )
    )
    print(f"report: {result.folder / 'report' / 'report.html'}")
