# A field brought in from files, as a user brings their own (README, "Bring your own field"):
# an example, not real data (scripts/make_midwest_corn.py writes both files, seeded). Eight rows
# of corn at 30 in (0.76 m) running north in central Iowa, 90 m long except where the field's
# northern edge curves south towards the west (the westernmost row ends 4 m short), read from a
# planting map (midwest_corn_rows.geojson: one WGS84 line per row, logged every 30 m with about
# 1 cm of scatter; each row's missing stretch becomes a gap of it), and the serpentine over its
# seven lanes as a robot would record it, one waypoint 3 m beyond each row entry and exit with
# about 2 cm of RTK scatter (midwest_corn_mission.csv). The map sets the rows and the field's
# geodetic origin (the start of the easternmost row); the generator plants, thins and shades
# them as ever. `cropnav serpentine --scenario midwest_corn` writes the driven path as GeoJSON
# beside the PNG.
base: serpentine
field:
  planting_map: midwest_corn_rows.geojson
  emergence: 0.93
  canopy_closure: 0.85
mission:
  waypoints_file: midwest_corn_mission.csv
