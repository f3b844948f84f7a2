"""Coarse to fine: tie planes and adjustment for any start, round by round.

The fine matching tolerates the trajectory errors of a roughly calibrated survey-grade system
(``match_distance`` 0.4 m, ``match_angle`` 2 deg). A fresh installation (a mounting known to a
degree), a 5 degree heading entered wrong, or passes a metre apart break it: the planes of the
passes do not match, or match wrongly, and the adjustment's priors hold the estimate back. So:

1. **Coarse tie planes in the same read.** Every read of the files that extracts the fine patches
   also extracts coarse ones (cells of [coarse] ``cell_size``, the fine thresholds doubled) and
   matches them with the loose [coarse] ``match_distance`` and ``match_angle``: the large surfaces
   (ground, facades) that tie the passes even when they are far apart.
2. **Do the passes agree?** 90 % of the coarse tie planes' patches lie within [coarse]
   ``agreement`` times the fine ``match_distance`` and ``match_angle`` of their common plane:
   the fine round can match them, and it goes on with the fine tie planes of this read.
3. **Otherwise a coarse round**: a coarse adjustment on the coarse tie planes (the calibration
   with the wide [coarse] priors, the trajectory as usual), then the noise is measured and the
   planes extracted again on the geometry those corrections give, and the agreement tested again:
   as often as it takes (while the agreement improves), at most [coarse] ``max_rounds`` times.
4. **The fine adjustment** estimates the whole correction from the delivered data again (the
   samples keep the delivered coordinates); its calibration priors are widened to twice what the
   coarse rounds found, so that they do not hold the estimate back.
5. **Priors the data pull against**: a calibration correction at more than [qa] ``prior_pull``
   a-priori sigmas is held back by its prior; that prior is widened to twice the estimate and the
   adjustment run again, at most [adjust] ``widen_priors`` times. A pull that remains is left to
   the verdict (red).

Every round is listed in the report with what it measured and why it was run.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..planes.coarse import Agreement, agreement
from ..planes.stage import Scanned, TiePlanesResult, extract_tie_planes, tie_planes_of
from ..project.mission import Mission
from ..qa.cells import CellsPlan
from ..runtime.executing import executing
from ..runtime.executors import Executor
from ..runtime.signals import check_stop
from ..segmentation.segments import Segmentation
from .corrections import Corrections
from .data import AdjustmentData
from .result import AdjustmentResult
from .settings import AdjustConfig, CoarseConfig
from .stage import adjust

__all__ = ["Round", "Calibrated", "tie_and_adjust", "widen_held_priors", "first_coarse"]

log = logging.getLogger(__name__)

#: what a widened prior becomes: this many times the estimate it held back
WIDEN = 2.0
#: the [adjust] sigma of each kind of calibration parameter, and its unit's scale from the
#: parameter vector (radians, metres, -)
PRIOR_OF = {
    "boresight": ("boresight_sigma", np.degrees(1.0)),
    "lever arm": ("lever_arm_sigma", 1.0),
    "range offset": ("range_offset_sigma", 1.0),
    "scan scale": ("scan_scale_sigma", 1.0),
}


@dataclass(frozen=True)
class Round:
    """One round of the procedure, as the report lists it."""

    number: int
    kind: Literal["coarse", "fine", "widened"]
    why: str  #: what made this round necessary
    tie_planes: int  #: tie planes it adjusted with
    noise: dict[str, float]  #: every sensor's measured noise on the round's geometry [m]
    agreement: str  #: the coarse planes' agreement on the round's geometry
    #: the calibration corrections it found: sensor -> boresight [deg] and lever arm [m]
    estimates: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    priors: dict[str, float] = field(default_factory=dict)  #: the calibration priors it used

    def row(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Calibrated:
    """The fine tie planes, the final adjustment, and every round that led to them."""

    tie_planes: TiePlanesResult
    adjustment: AdjustmentResult
    rounds: tuple[Round, ...]
    #: seconds spent extracting tie planes and adjusting, over every round
    seconds: dict[str, float] = field(default_factory=dict)


def _estimates(adj: AdjustmentResult) -> dict[str, dict[str, list[float]]]:
    return {
        name: {"boresight_deg": list(e.boresight_deg), "lever_arm_m": list(e.lever_arm_m)}
        for name, e in adj.sensor_estimates().items()
    }


def _priors(cfg: AdjustConfig) -> dict[str, float]:
    return {key: getattr(cfg, key) for key, _ in PRIOR_OF.values()}


def _widened(cfg: AdjustConfig, adj: AdjustmentResult, limit: float) -> AdjustConfig:
    """``cfg`` with every calibration prior that holds an estimate back (beyond ``limit``
    a-priori sigmas) widened to WIDEN times the largest such estimate."""
    changes: dict[str, float] = {}
    for name, kind, _ in adj.prior_pulls(limit):
        key, scale = PRIOR_OF[kind]
        i = adj.layout.names.index(name)
        value = WIDEN * abs(float(adj.theta[i])) * scale
        changes[key] = max(changes.get(key, getattr(cfg, key)), value)
    return dataclasses.replace(cfg, **changes)  # type: ignore[arg-type]


def widen_held_priors(
    adjusted: Callable[[AdjustConfig], AdjustmentResult],
    cfg: AdjustConfig,
    result: AdjustmentResult,
    limit: float,
    times: int,
) -> tuple[AdjustmentResult, list[tuple[AdjustmentResult, str]]]:
    """Step 5: while a calibration correction lies more than ``limit`` a-priori sigmas from zero
    (its prior holds it back), widen that prior (:func:`_widened`) and adjust again
    (``adjusted(config)``), at most ``times`` times. Returns the last result and every
    re-adjustment with the reason it was run."""
    out = []
    for _ in range(times):
        pulls = result.prior_pulls(limit)
        if not pulls:
            break
        cfg = _widened(cfg, result, limit)
        names = ", ".join(f"{name} at {ratio:.1f} a-priori sigmas" for name, _, ratio in pulls)
        result = adjusted(cfg)
        out.append((result, f"held back by its prior: {names}; the prior widened"))
    return result, out


def _covering(cfg: AdjustConfig, corrections: Corrections) -> AdjustConfig:
    """``cfg`` with the calibration priors wide enough for what the coarse rounds found."""
    bore = max((float(np.abs(v[:3]).max()) for v in corrections.sensor), default=0.0)
    lever = max((float(np.abs(v[3:6]).max()) for v in corrections.sensor), default=0.0)
    return dataclasses.replace(
        cfg,
        boresight_sigma=max(cfg.boresight_sigma, WIDEN * np.degrees(bore)),
        lever_arm_sigma=max(cfg.lever_arm_sigma, WIDEN * lever),
    )


def first_coarse(mission: Mission) -> CoarseConfig | None:
    """The coarse settings the first read extracts coarse patches with (step 1), or None where
    no coarse round can follow it ([coarse] mode = "never", or max_rounds = 0)."""
    coarse = mission.config.coarse
    return None if coarse.mode == "never" or coarse.max_rounds == 0 else coarse


def tie_and_adjust(
    mission: Mission,
    segmentation: Segmentation,
    first: Scanned | None = None,
    workers: int | None = None,
    executor: Executor | None = None,
    store: str | Path | None = None,
    adjust_workers: Callable[[], int] | None = None,
    cells: CellsPlan | None = None,
    decoded: Path | None = None,
) -> Calibrated:
    """Tie planes and the adjustment, coarse to fine as the data need (the module's steps).
    ``first``: the first round's read of the points as delivered, when it was made already (a
    run makes it first, its laser-on intervals the segmentation's:
    :func:`mmsqa.planes.stage.scan_mission`, with :func:`first_coarse`); else this reads.
    ``store``: where the patches' samples wait (:func:`mmsqa.planes.stage.extract_tie_planes`);
    ``adjust_workers``: how many local processes may form an adjustment's normal equations now
    (all cores by default); ``cells``: gather the swath separation's cells in the first read
    (of the points as delivered). ``decoded``: the folder of the files' decoded copies
    (:func:`mmsqa.runtime.executing.decoded_folder`), written in the first read, read after it."""

    seconds = {"planes": 0.0, "adjust": 0.0}

    def adjusted(data: TiePlanesResult | AdjustmentData, config: AdjustConfig) -> AdjustmentResult:
        check_stop()
        n = adjust_workers() if adjust_workers is not None else None
        start = time.perf_counter()
        try:
            return adjust(mission, data, segmentation, config=config, workers=n)
        finally:
            seconds["adjust"] += time.perf_counter() - start

    cfg = mission.config
    coarse, fine_adjust, limit = cfg.coarse, cfg.adjust, cfg.qa.prior_pull
    rounds: list[Round] = []
    corrections: Corrections | None = None
    delivered: tuple[Any, ...] = ()
    with executing(mission, workers, executor) as ex:
        previous: Agreement | None = None
        for k in range(coarse.max_rounds + 1):
            last = coarse.mode == "never" or k == coarse.max_rounds
            check_stop()
            start = time.perf_counter()
            if k == 0 and first is not None:
                ties = tie_planes_of(mission, first, segmentation, workers)
            else:
                ties = extract_tie_planes(
                    mission,
                    segmentation,
                    executor=ex,
                    store=store,
                    corrections=corrections,
                    coarse=None if last else coarse,
                    cells=cells if k == 0 else None,
                    decoded=decoded,
                )
            seconds["planes"] += time.perf_counter() - start
            delivered = delivered or ties.cells  # the first round reads the files as delivered
            if ties.coarse is None:
                break
            agree = agreement(ties.coarse.ties)
            wanted = coarse.mode == "always" and k == 0
            if not wanted and (agree.planes == 0 or agree.within(ties.config, coarse.agreement)):
                log.info("round %d: %s; the fine round follows", k + 1, agree.text())
                break
            if not wanted and previous is not None and not agree.better_than(previous):
                log.info(
                    "round %d: %s, no better than before; the fine round follows",
                    k + 1,
                    agree.text(),
                )
                break
            previous = agree
            why = (
                "[coarse] mode = always"
                if wanted
                else f"the passes disagree beyond the fine matching: {agree.text()}"
            )
            coarse_adj = adjusted(
                ties.coarse.samples,
                dataclasses.replace(
                    fine_adjust,
                    boresight_sigma=coarse.boresight_sigma,
                    lever_arm_sigma=coarse.lever_arm_sigma,
                ),
            )
            corrections = coarse_adj.corrections
            rounds.append(
                Round(
                    len(rounds) + 1,
                    "coarse",
                    why,
                    len(ties.coarse.ties),
                    {n.sensor: n.noise for n in ties.noise},
                    agree.text(),
                    _estimates(coarse_adj),
                    _priors(coarse_adj.config),
                )
            )
            log.info("coarse round %d: %s", len(rounds), agree.text())
        noise = {n.sensor: n.noise for n in ties.noise}
        final_agreement = agreement(ties.coarse.ties).text() if ties.coarse is not None else ""
        acfg = fine_adjust if corrections is None else _covering(fine_adjust, corrections)
        result = adjusted(ties, acfg)
        fine_why = (
            "the passes agree" if not rounds else "on the geometry the coarse rounds corrected"
        )
        rounds.append(
            Round(
                len(rounds) + 1,
                "fine",
                fine_why,
                len(ties.ties),
                noise,
                final_agreement,
                _estimates(result),
                _priors(result.config),
            )
        )
        result, widened = widen_held_priors(
            lambda c: adjusted(ties, c), acfg, result, limit, fine_adjust.widen_priors
        )
        for res, why in widened:
            rounds.append(
                Round(
                    len(rounds) + 1,
                    "widened",
                    why,
                    len(ties.ties),
                    noise,
                    final_agreement,
                    _estimates(res),
                    _priors(res.config),
                )
            )
    if delivered and not ties.cells:  # the swath separation's "before" from the first read
        ties = dataclasses.replace(ties, cells=delivered)
    return Calibrated(ties, result, tuple(rounds), seconds)
