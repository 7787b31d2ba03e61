"""Reads the polylines of an ESRI shapefile (its ``.shp``, ``.shx``, ``.dbf`` and ``.prj``), each
part a line, checks its parts against each other and converts them to WGS84."""

from __future__ import annotations

import itertools
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from pyproj import CRS, Transformer
from pyproj.exceptions import ProjError

from cropnav_gym.errors import short_repr
from cropnav_gym.geo.files import (
    MAX_FILE_BYTES,
    MAX_PRJ_BYTES,
    GeoFileError,
    Line,
    check_coordinates,
    read_text,
)

#: pyshp's shape types of lines: POLYLINE, POLYLINEZ, POLYLINEM (their z and m are ignored)
_SHAPEFILE_LINES = {3: "POLYLINE", 13: "POLYLINEZ", 23: "POLYLINEM"}
_NULL_SHAPE = 0


def _companion(path: Path, suffix: str) -> Path | None:
    """The file beside a shapefile's ``.shp`` with ``suffix`` (either case), if there is one."""
    for candidate in (path.with_suffix(suffix), path.with_suffix(suffix.upper())):
        if candidate.is_file():
            return candidate
    return None


def read_shapefile_lines(path: Path) -> list[Line]:
    """The lines of a shapefile (see :func:`cropnav_gym.geo.readers.read_line_features`)."""
    import shapefile  # pyshp

    if not path.is_file():
        read_text(path)  # names why: missing, a directory, not a file
    shx, dbf = _companion(path, ".shx"), _companion(path, ".dbf")
    if shx is None or dbf is None:
        missing = [f"{path.stem}{s}" for s, found in ((".shx", shx), (".dbf", dbf)) if not found]
        raise GeoFileError(
            f"no {' or '.join(missing)} beside it: a shapefile is its .shp with its .shx (the "
            "index) and its .dbf (the records), all three needed"
        )
    prj = _companion(path, ".prj")
    if prj is None:
        raise GeoFileError(
            f"no {path.stem}.prj beside it: a shapefile's coordinate system is in its .prj "
            "file, without which its coordinates cannot be placed"
        )
    try:
        crs = CRS.from_wkt(read_text(prj, MAX_PRJ_BYTES))
        to_wgs84 = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    except GeoFileError as error:
        raise GeoFileError(f"{prj.name}: {error}") from None
    except ProjError as error:  # CRSError among them
        raise GeoFileError(f"{prj.name}: not a coordinate system PROJ knows: {error}") from None
    for part in (path, shx, dbf):
        size = part.stat().st_size
        if size > MAX_FILE_BYTES:
            raise GeoFileError(
                f"{part.name} is {size:,} bytes, more than the {MAX_FILE_BYTES:,} read"
            )
    shapes, records, indexed = _shapefile_contents(shapefile, path, shx, dbf)
    if not len(shapes) == len(records) == indexed:
        raise GeoFileError(
            f"its parts disagree: {len(shapes)} shapes in {path.name}, {indexed} in its .shx "
            f"and {len(records)} records in its .dbf (a part cut short, or from another "
            "shapefile?)"
        )
    lines: list[Line] = []
    for i, ((starts, points), properties) in enumerate(zip(shapes, records, strict=True)):
        if not points:  # a null shape: a record without a line
            continue
        if starts[:1] != [0] or any(b <= a for a, b in itertools.pairwise(starts)):
            raise GeoFileError(f"record {i + 1}: its parts {short_repr(starts)} are damaged")
        if starts[-1] >= len(points):
            raise GeoFileError(f"record {i + 1}: a part starts past its {len(points)} points")
        for start, stop in itertools.pairwise([*starts, len(points)]):
            where = f"line {len(lines) + 1}"
            xy = np.asarray(points[start:stop], dtype=np.float64)
            if len(xy) < 2:
                raise GeoFileError(f"{where}: needs two or more points, got {len(xy)}")
            lon, lat = to_wgs84.transform(xy[:, 0], xy[:, 1])
            lat, lon = np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)
            check_coordinates(list(lat), list(lon), [where] * len(lat), None)
            lines.append(Line(lat, lon, properties, i))
    if not lines:
        raise GeoFileError("holds no lines")
    return lines


def _shapefile_contents(
    shapefile: Any, shp: Path, shx: Path, dbf: Path
) -> tuple[list[tuple[list[int], list[tuple[float, float]]]], list[dict[str, Any]], int]:
    """Each shape of a polyline shapefile as (its parts' first points, its (x, y) points),
    each record's fields, and the number of shapes its index holds.

    The shapes are read from the ``.shp`` to its end, not through the index, so that the
    index is checked against them rather than trusted.

    Raises:
        GeoFileError: the parts cannot be read (cut short, damaged, random bytes), or hold
            other shapes than polylines.
    """
    indexed = _shx_count(shp, shx)
    try:
        with (
            warnings.catch_warnings(),
            open(shp, "rb") as shp_file,
            open(dbf, "rb") as dbf_file,
        ):
            # a header that declares another size than the file's: cut short or padded
            warnings.simplefilter("error", shapefile.PossiblyCorruptFileHeader)
            reader = shapefile.Reader(shp=shp_file, dbf=dbf_file, encodingErrors="replace")
            with reader:
                kind = reader.shapeType
                if kind not in _SHAPEFILE_LINES:
                    name = shapefile.SHAPETYPE_LOOKUP.get(kind, short_repr(kind))
                    raise GeoFileError(f"expected polylines (one per row), got shape type {name}")
                shapes = []
                for k, shape in enumerate(reader.iterShapes()):
                    if shape.shapeType not in (kind, _NULL_SHAPE):
                        raise GeoFileError(
                            f"record {k + 1} is of shape type {short_repr(shape.shapeType)}, "
                            f"not the {_SHAPEFILE_LINES[kind]} its header declares (damaged?)"
                        )
                    points = getattr(shape, "points", None) or []
                    starts = [int(v) for v in getattr(shape, "parts", None) or []]
                    shapes.append((starts, [(float(x), float(y)) for x, y, *_ in points]))
                records = [dict(record.as_dict()) for record in reader.iterRecords()]
    except GeoFileError:
        raise
    except Exception as error:
        # pyshp parses the binary parts as they come: a damaged one fails anywhere in it, with
        # whatever Python error its parsing meets (struct.error, KeyError, its own ...)
        raise GeoFileError(
            f"cannot read it as a shapefile (cut short or damaged?): "
            f"{type(error).__name__}: {short_repr(str(error))}"
        ) from None
    return shapes, records, indexed


def _shx_count(shp: Path, shx: Path) -> int:
    """The number of shapes a shapefile's index (``.shx``) holds, each entry checked against
    the record of the ``.shp`` it points at: after a 100-byte header (file code 9994 in bytes
    0 to 4, the file's length in 16-bit words in bytes 24 to 28, then the ``.shp``'s own
    version, shape type and bounding box), 8 bytes per record, its offset and length in
    16-bit words, as each ``.shp`` record's 8-byte header gives them.

    Raises:
        GeoFileError: the index is cut short, padded, damaged or another shapefile's.
    """
    index, shapes = shx.read_bytes(), shp.read_bytes()

    def word(data: bytes, at: int) -> int:
        return int.from_bytes(data[at : at + 4], "big") * 2  # 16-bit words, in bytes

    if len(shapes) < 100 or word(shapes, 0) != 2 * 9994:
        raise GeoFileError("cannot read it as a shapefile: no .shp header (cut short or damaged?)")
    count, rest = divmod(len(index) - 100, 8)
    if count < 0 or rest or word(index, 0) != 2 * 9994 or word(index, 24) != len(index):
        raise GeoFileError(
            f"its {shx.name} is damaged: {len(index):,} bytes, not a 100-byte header that "
            "declares them followed by 8 bytes per shape (cut short?)"
        )
    if index[28:100] != shapes[28:100]:  # the version, shape type and bounding box
        raise GeoFileError(
            f"its {shx.name} is damaged or another shapefile's: its header differs from "
            f"{shp.name}'s (shape type, bounding box)"
        )
    at = 100
    for k in range(count):
        offset, length = word(index, 100 + 8 * k), word(index, 104 + 8 * k)
        if offset != at or at + 8 > len(shapes) or word(shapes, at + 4) != length:
            raise GeoFileError(
                f"its {shx.name} does not index {shp.name}: entry {k + 1} gives a record of "
                f"{length} bytes at byte {offset}, where the record at byte {at} differs "
                "(damaged, or another shapefile's index?)"
            )
        at += 8 + length
    if at != len(shapes):
        raise GeoFileError(
            f"its {shx.name} indexes {count} records ending at byte {at:,}, but {shp.name} is "
            f"{len(shapes):,} bytes (damaged, or another shapefile's index?)"
        )
    return count
