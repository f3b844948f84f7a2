"""The adjustment's input: sampled points of the tie planes and of the control as the lidar sees
it, plus the surveyed control. Built from the planes stage, or read back from its
``tie-samples.npz`` so that ``mmsqa adjust`` can run on a saved planes result.

All coordinates are in the local frame [m], times in trajectory seconds [s], scanner vectors in
the scanner frame [m] (recovered with the nominal calibration).
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..io.atomic import atomic_path

if TYPE_CHECKING:
    from ..planes.control import ControlObservation
    from ..planes.match import TiePlane
    from ..project.mission import Mission

__all__ = ["AdjustmentData"]

KINDS = ("plane", "target")


@dataclass(frozen=True)
class AdjustmentData:
    file_sensor: NDArray[np.str_]  #: (F,) sensor name of every file
    file_pass: NDArray[np.int64]  #: (F,) 1-based laser-on interval (pass) of every file
    #: (F,) noise of every file's sensor as the planes stage measured it [m]; 0: not measured
    #: (:mod:`mmsqa.planes.noise`); the adjustment's point sigma follows from it
    file_noise: NDArray[np.float64]
    # samples of the tie planes
    tie_xyz: NDArray[np.float64]  #: (N, 3)
    tie_t: NDArray[np.float64]  #: (N,)
    tie_r: NDArray[np.float64]  #: (N, 3)
    tie_file: NDArray[np.int64]  #: (N,)
    tie_plane: NDArray[np.int64]  #: (N,) tie-plane id
    tie_index: NDArray[np.int64]  #: (N,) index of the point among its sensor's points in its file
    # every look (file, time) in which a control point was located
    look_control: NDArray[np.int64]  #: (L,) index into the control arrays
    look_file: NDArray[np.int64]  #: (L,)
    look_kind: NDArray[np.int64]  #: (L,) 0 plane, 1 target
    look_centre: NDArray[np.float64]  #: (L, 3) lidar plane centroid or target centre
    look_normal: NDArray[np.float64]  #: (L, 3) lidar plane normal
    look_time: NDArray[np.float64]  #: (L,)
    look_covariance: NDArray[
        np.float64
    ]  #: (L, 3, 3) of a located target centre [m^2]; NaN for planes
    # the points of every look: plane points, or the bright points of a target
    control_xyz: NDArray[np.float64]  #: (M, 3)
    control_t: NDArray[np.float64]  #: (M,)
    control_r: NDArray[np.float64]  #: (M, 3)
    control_look: NDArray[np.int64]  #: (M,) index of the look
    # the surveyed control
    control_ids: NDArray[np.str_]  #: (C,)
    control_role: NDArray[np.str_]  #: (C,) "control" or "check"
    control_kind: NDArray[np.str_]  #: (C,) "plane" or "target"
    control_local: NDArray[np.float64]  #: (C, 3) surveyed position, local frame
    control_sigma: NDArray[np.float64]  #: (C, 2) horizontal, vertical survey sigma [m]

    @property
    def control_file(self) -> NDArray[np.int64]:
        return self.look_file[self.control_look]

    @property
    def control_index(self) -> NDArray[np.int64]:
        return self.look_control[self.control_look]

    @classmethod
    def from_planes(
        cls,
        mission: Mission,
        ties: Sequence[TiePlane],
        looks: Sequence[ControlObservation],
        files: Sequence[tuple[str, str, int]],
        noise: Mapping[str, float] | None = None,
    ) -> AdjustmentData:
        """From the selected tie planes of ``mission``, every look at a control point, the
        (sensor, path, pass) of every file and every sensor's measured noise [m]."""
        tie: dict[str, list[NDArray[Any]]] = {
            k: [] for k in ("xyz", "t", "r", "file", "plane", "index")
        }
        for t in ties:
            for p in t.patches:
                tie["xyz"].append(p.sample_xyz)
                tie["t"].append(p.sample_t)
                tie["r"].append(p.sample_r)
                tie["file"].append(np.full(len(p.sample_t), p.file))
                tie["plane"].append(np.full(len(p.sample_t), t.id))
                tie["index"].append(p.sample_index)
        looks = [o for o in looks if o.seen]
        ctrl = mission.control
        n_ctrl = 0 if ctrl is None else len(ctrl)
        return cls(
            file_sensor=np.array([f[0] for f in files], dtype=str),
            file_pass=np.array([f[2] for f in files], dtype=np.int64),
            file_noise=np.array([(noise or {}).get(f[0], 0.0) for f in files], dtype=np.float64),
            tie_xyz=_cat(tie["xyz"], (0, 3)),
            tie_t=_cat(tie["t"], (0,)),
            tie_r=_cat(tie["r"], (0, 3)),
            tie_file=_cat(tie["file"], (0,), np.int64),
            tie_plane=_cat(tie["plane"], (0,), np.int64),
            tie_index=_cat(tie["index"], (0,), np.int64),
            look_control=np.array([o.control for o in looks], dtype=np.int64),
            look_file=np.array([o.file for o in looks], dtype=np.int64),
            look_kind=np.array([KINDS.index(o.kind) for o in looks], dtype=np.int64),
            look_centre=np.array([o.centroid for o in looks]).reshape(-1, 3),
            look_normal=np.array([o.normal for o in looks]).reshape(-1, 3),
            look_time=np.array([o.time for o in looks], dtype=np.float64),
            look_covariance=np.array([o.covariance for o in looks]).reshape(-1, 3, 3),
            control_xyz=_cat([o.sample_xyz for o in looks], (0, 3)),
            control_t=_cat([o.sample_t for o in looks], (0,)),
            control_r=_cat([o.sample_r for o in looks], (0, 3)),
            control_look=_cat(
                [np.full(len(o.sample_t), i) for i, o in enumerate(looks)], (0,), np.int64
            ),
            control_ids=np.array([] if ctrl is None else list(ctrl.ids), dtype=str),
            control_role=np.array([] if ctrl is None else list(ctrl.role), dtype=str),
            control_kind=np.array([] if ctrl is None else list(ctrl.kind), dtype=str),
            control_local=mission.control_local().reshape(-1, 3),
            control_sigma=(
                np.zeros((0, 2))
                if ctrl is None
                else np.column_stack([ctrl.sigma_h, ctrl.sigma_v]).reshape(n_ctrl, 2)
            ),
        )

    def save(self, path: str | Path) -> None:
        # not compressed: float64 samples shrink by a third at most, and deflating them costs
        # twenty times the time of writing them
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **{f.name: getattr(self, f.name) for f in fields(self)})

    @classmethod
    def load(cls, path: str | Path) -> AdjustmentData:
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [f.name for f in fields(cls) if f.name not in z.files]
                if missing:
                    raise InputError(
                        path,
                        f"not a tie-samples file: no {', '.join(missing)}",
                        "Run `mmsqa planes` again to write it.",
                    )
                return cls(**{f.name: z[f.name] for f in fields(cls)})
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise InputError(
                path,
                f"cannot read the tie samples ({exc})",
                "Run `mmsqa planes` again to write it.",
            ) from exc


def _cat(parts: list, empty: tuple, dtype: type = np.float64) -> NDArray:
    return np.concatenate(parts).astype(dtype) if parts else np.zeros(empty, dtype)
