"""LAS/LAZ 1.2-1.4, point formats 0-10, through laspy with the lazrs backend.

Reading is always in chunks (:meth:`LasSource.chunks`); writing (:class:`LasSink`) keeps the input's
point format, every dimension, extra bytes, VLRs and CRS, and is atomic.

The CRS comes from the WKT VLR or the GeoTIFF keys. GeoTIFF keys that laspy cannot turn into a CRS
(a user-defined projected CRS given by its projection code and ellipsoid, as some airborne systems
write) are interpreted here; heights use VerticalUnitsGeoKey when present.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

import laspy
import numpy as np
import pyproj
from numpy.typing import NDArray

from ..compiled.las import scaled_xyz
from ..core.frames import PointCrs
from ..errors import CrsError, InputError, OutputError
from .atomic import atomic_path
from .decoded import DecodedWriter, is_complete, read_records

__all__ = ["LasSource", "LasSink", "xyz_of", "extent", "DEFAULT_CHUNK"]

DEFAULT_CHUNK = 1_000_000


def _read_errors() -> tuple[type[BaseException], ...]:
    errors: tuple[type[BaseException], ...] = (laspy.errors.LaspyException, OSError, ValueError)
    try:
        import lazrs

        errors += (lazrs.LazrsError,)
    except ImportError:  # lazrs is a dependency; without it laspy reports LAZ itself
        pass
    return errors


READ_ERRORS = _read_errors()

_UNIT_TO_METRE = {9001: 1.0, 9002: 0.3048, 9003: 1200.0 / 3937.0}


def _geokey_values(header: laspy.LasHeader) -> dict[int, object]:
    keys_vlr = header.vlrs.get("GeoKeyDirectoryVlr")
    if not keys_vlr:
        return {}
    doubles_vlr = header.vlrs.get("GeoDoubleParamsVlr")
    ascii_vlr = header.vlrs.get("GeoAsciiParamsVlr")
    doubles = (
        [float(d.value if hasattr(d, "value") else d) for d in doubles_vlr[0].doubles]
        if doubles_vlr
        else []
    )
    text = "".join(ascii_vlr[0].strings) if ascii_vlr else ""
    out: dict[int, object] = {}
    for key in keys_vlr[0].geo_keys:
        if key.tiff_tag_location == 0:
            out[key.id] = int(key.value_offset)
        elif key.tiff_tag_location == 34736 and key.value_offset < len(doubles):
            out[key.id] = doubles[key.value_offset]
        elif key.tiff_tag_location == 34737:
            out[key.id] = text[key.value_offset : key.value_offset + key.count].strip("|")
    return out


def _user_defined_crs(keys: dict[int, object], path: Path) -> pyproj.CRS | None:
    """A projected CRS from ProjectionGeoKey (an EPSG conversion) plus the geographic keys."""
    conversion = keys.get(3074)
    if not isinstance(conversion, int) or conversion in (0, 32767):
        return None
    unit = keys.get(3076, 9001)
    if unit != 9001:
        raise CrsError(
            path,
            f"the GeoTIFF keys define a user-defined projected CRS in unit code {unit}",
            "Set [project] crs in the project file to the CRS of this file",
        )
    gcs = keys.get(2048)
    if isinstance(gcs, int) and 0 < gcs < 32767:
        geodetic = pyproj.CRS.from_epsg(gcs)
    else:
        a, inv_f = keys.get(2057), keys.get(2059)
        if not isinstance(a, float) or not isinstance(inv_f, float):
            return None
        if abs(a - 6378137.0) < 1e-3 and abs(inv_f - 298.257223563) < 1e-9:
            geodetic = pyproj.CRS.from_epsg(4326)
        else:
            ellipsoid = pyproj.crs.datum.CustomEllipsoid(
                semi_major_axis=a, inverse_flattening=inv_f
            )
            geodetic = pyproj.crs.GeographicCRS(
                datum=pyproj.crs.datum.CustomDatum(ellipsoid=ellipsoid)
            )
    op = pyproj.crs.CoordinateOperation.from_epsg(conversion)
    name = str(keys.get(1026) or keys.get(3073) or op.name).split("|")[0]
    return pyproj.crs.ProjectedCRS(conversion=op, geodetic_crs=geodetic, name=name)


def read_las_crs(header: laspy.LasHeader, path: Path) -> PointCrs | None:
    """The CRS a LAS header declares, or None when it declares none."""
    keys = _geokey_values(header)
    vertical = keys.get(4099)
    z_to_metre = _UNIT_TO_METRE.get(vertical) if isinstance(vertical, int) else None
    try:
        crs = header.parse_crs()
    except Exception as exc:  # laspy raises its own and pyproj errors for broken VLRs
        raise CrsError(
            path,
            f"the CRS in the file header cannot be read ({exc})",
            "Set [project] crs in the project file",
        ) from None
    if crs is None and keys:
        crs = _user_defined_crs(keys, path)
    if crs is None:
        return None
    return PointCrs.from_crs(crs, z_to_metre, source=str(path))


def xyz_of(points: laspy.ScaleAwarePointRecord) -> NDArray[np.float64]:
    """Scaled coordinates (N, 3) in the file's CRS units: laspy's ``x``, ``y``, ``z`` in one
    compiled pass (the same numbers)."""

    return scaled_xyz(
        np.asarray(points.X),
        np.asarray(points.Y),
        np.asarray(points.Z),
        np.asarray(points.scales, np.float64),
        np.asarray(points.offsets, np.float64),
    )


def extent(paths: Iterable[str | Path]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The smallest and largest x, y, z of the files together, from their headers [stored
    units]."""
    mins, maxs = [], []
    for p in paths:
        with LasSource.open(p, threads=False) as src:
            mins.append(np.asarray(src.header.mins, float))
            maxs.append(np.asarray(src.header.maxs, float))
    return np.min(mins, axis=0), np.max(maxs, axis=0)


#: the dimensions of the LAS 1.4 LAZ layer that x and y are in (always decompressed)
_XY_LAYER = frozenset({"x", "y", "return_number", "number_of_returns", "scanner_channel"})


@dataclass
class LasSource:
    """One LAS/LAZ file opened for chunked reading. Use as a context manager."""

    path: Path
    header: laspy.LasHeader
    _reader: laspy.LasReader
    #: the file's decoded copy, open, when the points are read from it (:mod:`mmsqa.io.decoded`)
    _copy: BinaryIO | None = None
    #: where the decoded copy goes as the file is read through (``keep``), none yet
    _keep: Path | None = None
    _next: int = 0  #: the copy's next point to read (``read``)

    @classmethod
    def open(
        cls,
        path: str | Path,
        only: tuple[str, ...] = (),
        threads: bool = True,
        decoded: Path | None = None,
        keep: bool = False,
    ) -> LasSource:
        """Open ``path``; ``only`` names the dimensions to decompress besides x and y (e.g.
        ``("gps_time",)``; their LAZ layers: x, y, the return numbers and the scanner channel
        are one), which makes reading a few dimensions of a LAS 1.4 LAZ file much faster.
        Others read as zero.
        ``threads``: decompress LAZ on all cores (off inside worker processes).
        ``decoded``: the file's decoded copy (:mod:`mmsqa.io.decoded`): where it is complete,
        the points are read from it (every dimension) and nothing is decoded; where it is not,
        with ``keep``, every dimension is decoded and :meth:`chunks` writes the copy as it
        reads the file through."""

        path = Path(path)
        if not path.is_file():
            raise InputError(
                path, "the point-cloud file does not exist", "Check the [[sensors]] files"
            )
        keep = keep and decoded is not None
        try:
            selection = laspy.DecompressionSelection.all()
            if only and not keep:
                selection = laspy.DecompressionSelection.XY_RETURNS_CHANNEL
                for name in only:
                    if name not in _XY_LAYER:  # those come with x and y
                        layers = laspy.DecompressionSelection.__members__
                        selection |= layers.get(name.upper(), layers["ALL_EXTRA_BYTES"])
            backend = laspy.LazBackend.LazrsParallel if threads else laspy.LazBackend.Lazrs
            reader = laspy.open(path, laz_backend=backend, decompression_selection=selection)
        except READ_ERRORS as exc:
            raise InputError(
                path,
                f"is not a readable LAS/LAZ file ({exc})",
                "The file is damaged or truncated; copy or export it again",
            ) from None
        if decoded is not None and is_complete(decoded, reader.header):  # the header is the file's
            return cls(path, reader.header, reader, open(decoded, "rb"))
        # an uncompressed file is read as fast as its copy would be: none is made of it
        keep = keep and bool(reader.header.are_points_compressed)
        return cls(path, reader.header, reader, None, decoded if keep else None)

    def __enter__(self) -> LasSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._reader.close()
        if self._copy is not None:
            self._copy.close()

    @property
    def from_copy(self) -> bool:
        """Are the points read from the file's decoded copy (nothing decoded)."""
        return self._copy is not None

    @property
    def point_count(self) -> int:
        return int(self.header.point_count)

    @property
    def has_gps_time(self) -> bool:
        return "gps_time" in self.header.point_format.dimension_names

    @property
    def adjusted_standard_time(self) -> bool:
        """True when gps_time is adjusted standard GPS time, False for GPS seconds of week."""
        return bool(int(self.header.global_encoding.gps_time_type))

    def crs(self, fallback: PointCrs | None = None) -> PointCrs:
        """The file's CRS, else ``fallback`` (the project CRS); an error when neither exists."""
        crs = read_las_crs(self.header, self.path)
        if crs is None:
            if fallback is None:
                raise CrsError(
                    self.path,
                    "the file declares no CRS (no WKT or GeoTIFF keys) and the project names none",
                    'Set [project] crs = "EPSG:<code>" in the project file',
                )
            return fallback
        return crs

    def chunks(self, size: int = DEFAULT_CHUNK) -> Iterator[laspy.ScaleAwarePointRecord]:
        """Yield the points in chunks of at most ``size``; NaN-free by construction (integers).
        From the decoded copy where there is one; else decoded, and written into the copy that
        ``keep`` asked for (it takes its name when the last chunk was read)."""

        if self._copy is not None:
            for start in range(0, self.point_count, size):
                yield self._from_copy(start, size)
            return
        writer = None if self._keep is None else DecodedWriter(self._keep, self.header)
        try:
            for points in self._reader.chunk_iterator(size):
                if writer is not None:
                    writer.add(points)
                yield points
            if writer is not None:
                writer.finish()
        except READ_ERRORS as exc:
            raise InputError(
                self.path, f"is damaged or truncated ({exc})", "Export the file again"
            ) from None
        finally:
            if writer is not None:
                writer.discard()  # nothing left once finished: only a copy cut short goes

    def window(self, start: int, count: int) -> laspy.ScaleAwarePointRecord:
        """``count`` points (fewer at the end) from point ``start`` on; a LAZ file decompresses
        only from the start of the chunk that holds it."""
        if self._copy is not None:
            return self._from_copy(start, count)
        try:
            self._reader.seek(min(start, self.point_count))
            return self._reader.read_points(count)
        except READ_ERRORS as exc:
            raise InputError(
                self.path, f"is damaged or truncated ({exc})", "Export the file again"
            ) from None

    def read(self, count: int) -> laspy.ScaleAwarePointRecord:
        """The next ``count`` points (fewer at the end)."""
        if self._copy is not None:
            return self._from_copy(self._next, count)
        try:
            return self._reader.read_points(count)
        except READ_ERRORS as exc:
            raise InputError(
                self.path, f"is damaged or truncated ({exc})", "Export the file again"
            ) from None

    def _from_copy(self, start: int, count: int) -> laspy.ScaleAwarePointRecord:
        """``count`` records from ``start`` on, read from the decoded copy (:meth:`read` goes on
        after them); a copy lost meanwhile is an error (it is scratch of this run)."""

        assert self._copy is not None, "only with a decoded copy"
        try:
            points = read_records(self._copy, self.header, start, count)
        except OSError as exc:
            raise InputError(
                self.path,
                f"its decoded copy cannot be read ({exc})",
                "Run again; [execution] decoded_copy = false decodes every read",
            ) from None
        self._next = min(start, self.point_count) + len(points)
        return points

    def require_scanner_channel(self, sensor: str) -> None:
        """An error when the points have no scanner channel for ``sensor`` to be taken by."""
        if "scanner_channel" not in self.header.point_format.dimension_names:
            raise InputError(
                self.path,
                f"sensor {sensor} takes its points by scanner channel, and point format "
                f"{self.header.point_format.id} has none",
                "Export with point format 6-10 (LAS 1.4), or one file per scanner with no channel set",
            )

    def require_gps_time(self) -> None:
        if not self.has_gps_time:
            raise InputError(
                self.path,
                f"point format {self.header.point_format.id} has no GPS time",
                "mmsqa needs per-point GPS time: export with point format 1, 3, 5 or 6-10",
            )


class LasSink:
    """Chunked, atomic LAS/LAZ writer that keeps a template header's format, VLRs and CRS.

    Compression follows the target's suffix (.laz or .las). The file appears under its name only
    when :meth:`close` succeeds; an exception inside the ``with`` block leaves nothing behind.
    """

    def __init__(
        self,
        path: str | Path,
        header: laspy.LasHeader,
        protect: tuple[Path, ...] = (),
        threads: bool = True,
    ) -> None:
        self.path = Path(path)
        self.header = header
        #: compress on all cores; never in a forked worker process, whose parent may have started
        #: the codec's thread pool already (its threads do not survive the fork: a deadlock)
        self.threads = threads
        self._atomic = atomic_path(self.path, protect)
        self._writer: laspy.LasWriter | None = None
        self._protect = protect

    def __enter__(self) -> LasSink:
        tmp = self._atomic.__enter__()
        compress = self.path.suffix.lower() == ".laz"
        self._writer = laspy.open(
            tmp,
            mode="w",
            header=self.header,
            do_compress=compress,
            laz_backend=(laspy.LazBackend.LazrsParallel if self.threads else laspy.LazBackend.Lazrs)
            if compress
            else None,
        )
        return self

    def write(self, points: laspy.ScaleAwarePointRecord) -> None:
        assert self._writer is not None, "use LasSink as a context manager"
        try:
            self._writer.write_points(points)
        except READ_ERRORS as err:
            raise self._failed(err) from err

    def _failed(self, err: BaseException) -> OutputError:
        return OutputError(
            f"{self.path}: the file could not be written ({err}); nothing was left under "
            "this name. Free disk space or choose another output folder, and run again"
        )

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        # the file takes its name only after a close that succeeded: a close that fails (a full
        # disk, a file-size limit) removes the temporary file and raises, as an error inside
        # the block does
        failure: BaseException | None = None
        if self._writer is not None:
            try:
                self._writer.close()
            except BaseException as err:
                failure = err
        if exc is None and failure is not None:
            error = self._failed(failure) if isinstance(failure, READ_ERRORS) else failure
            self._atomic.__exit__(type(error), error, failure.__traceback__)
            raise error from failure
        self._atomic.__exit__(exc_type, exc, tb)
