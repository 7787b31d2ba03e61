"""Write the example field envs/midwest_corn: a planting map and a recorded mission, made up.

    .venv/bin/python scripts/make_midwest_corn.py

An example, not real data: eight rows of corn at 30 in (0.76 m) running north in central Iowa,
90 m long except where the field's northern edge curves south towards the west (a row ends up
to 4 m short), logged by the planter every 30 m with about 1 cm of scatter
(``midwest_corn_rows.geojson``); and the serpentine over the seven lanes as a robot would record
it, one waypoint 3 m beyond each row entry and exit, with about 2 cm of RTK scatter
(``midwest_corn_mission.csv``). Seeded: the same files every time.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from cropnav_gym.geo.frame import LocalFrame

ENVS = Path(__file__).resolve().parents[1] / "envs"
ORIGIN = (41.98512, -93.69175)  # [deg] the easternmost row's southern end
ROWS, SPACING, LENGTH = 8, 0.76, 90.0  # [-], [m], [m]
EDGE = 4.0  # [m] how much shorter the westernmost row is: the northern edge's curve
LOGGED_EVERY = 30.0  # [m] the planter's vertices along a row
MARGIN = 3.0  # [m] a waypoint beyond a row's end
SCATTER_ROWS, SCATTER_MISSION = 0.01, 0.02  # [m] per axis


def row_end(y: float) -> float:
    """[m] where the row at ``y`` (west of the first) ends: the edge curves south westwards."""
    return LENGTH - EDGE * (y / ((ROWS - 1) * SPACING)) ** 2


def main() -> None:
    """Write both files into envs/."""
    rng = np.random.default_rng(20261219)
    frame = LocalFrame(*ORIGIN, bearing=0.0)  # x north along the rows, y west across them
    features = []
    for k in range(ROWS):
        y = k * SPACING
        end = row_end(y)
        along = np.r_[np.arange(0.0, end - 1.0, LOGGED_EVERY), end]
        xy = np.c_[along, np.full(along.size, y)] + rng.normal(0.0, SCATTER_ROWS, (along.size, 2))
        lat, lon = frame.to_latlon(xy)
        coordinates = [
            [round(float(o), 8), round(float(a), 8)] for a, o in zip(lat, lon, strict=True)
        ]
        features.append(
            {
                "type": "Feature",
                "properties": {"row": k + 1},
                "geometry": {"type": "LineString", "coordinates": coordinates},
            }
        )
    collection = {
        "type": "FeatureCollection",
        "name": "midwest_corn_rows",
        "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}},
        "features": features,
    }
    lines = ",\n".join(json.dumps(feature) for feature in features)
    head = json.dumps({k: v for k, v in collection.items() if k != "features"})[:-1]
    (ENVS / "midwest_corn_rows.geojson").write_text(f'{head}, "features": [\n{lines}\n]}}\n')

    rows = ["lat,lon,label"]
    for lane in range(ROWS - 1):
        y = (lane + 0.5) * SPACING
        north = max(row_end(lane * SPACING), row_end((lane + 1) * SPACING)) + MARGIN
        ends = [(-MARGIN, "entry"), (north, "exit")]
        if lane % 2:  # the serpentine: every other lane from the north
            ends = [(north, "entry"), (-MARGIN, "exit")]
        for x, label in ends:
            xy = np.array([[x, y]]) + rng.normal(0.0, SCATTER_MISSION, (1, 2))
            lat, lon = frame.to_latlon(xy)
            rows.append(f"{float(lat[0]):.8f},{float(lon[0]):.8f},lane{lane + 1}-{label}")
    (ENVS / "midwest_corn_mission.csv").write_text("\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
