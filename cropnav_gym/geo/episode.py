"""Writes an episode as a map: its driven path, mission, recoveries and interventions as a
GeoJSON FeatureCollection in latitude/longitude, for QGIS or any web map."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from cropnav_gym.geo.frame import LocalFrame


def episode_geojson(
    frame: LocalFrame,
    trajectory: np.ndarray,
    recoveries: Sequence[dict[str, Any]] = (),
    interventions: Sequence[dict[str, Any]] = (),
    mission: np.ndarray | None = None,
    properties: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """An episode as a GeoJSON FeatureCollection in WGS84 (RFC 7946: [lon, lat]).

    Args:
        frame: the field's frame.
        trajectory: (k, 2) driven path [m]; NaN rows (where the robot was put back) split it,
            so the path is a MultiLineString of the stretches driven.
        recoveries: where each recovery began: dicts with ``x``, ``y`` [m] and more properties.
        interventions: where each intervention happened, alike.
        mission: (m, 2) the mission path [m], or None.
        properties: properties of the driven path's feature (say the run's metrics).
    """
    trajectory = np.asarray(trajectory, dtype=np.float64).reshape(-1, 2)
    stretches: list[list[np.ndarray]] = []
    current: list[np.ndarray] = []
    for point in trajectory:
        if np.isnan(point).any():
            stretches.append(current)
            current = []
        else:
            current.append(point)
    stretches.append(current)
    features = [
        {
            "type": "Feature",
            "geometry": {
                "type": "MultiLineString",
                "coordinates": [_lonlat(frame, np.array(s)) for s in stretches if len(s) >= 2],
            },
            "properties": {"kind": "driven_path", **(properties or {})},
        }
    ]
    if mission is not None and len(mission) >= 2:
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": _lonlat(frame, mission)},
                "properties": {"kind": "mission"},
            }
        )
    for kind, events in (("recovery", recoveries), ("intervention", interventions)):
        for event in events:
            (position,) = _lonlat(frame, np.array([[event["x"], event["y"]]]))
            extra = {k: _plain(v) for k, v in event.items() if k not in ("x", "y")}
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": position},
                    "properties": {"kind": kind, **extra},
                }
            )
    return {"type": "FeatureCollection", "features": features}


def _lonlat(frame: LocalFrame, xy: np.ndarray) -> list[list[float]]:
    # 1e-8 deg ≈ 1 mm: RFC 7946 §11.2 advises no more precision than the data has
    lat, lon = frame.to_latlon(xy)
    return [[round(float(o), 8), round(float(a), 8)] for a, o in zip(lat, lon, strict=True)]


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    return value
