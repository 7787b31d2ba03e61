"""Geodesy: WGS84 latitude/longitude ↔ a field's local frame, and the files that hold them.

- :mod:`~cropnav_gym.geo.frame`: a field's frame (:class:`~cropnav_gym.geo.frame.LocalFrame`)
  and geodesic distance;
- :mod:`~cropnav_gym.geo.readers`: waypoint files (CSV, GeoJSON) and line maps (GeoJSON,
  shapefiles), read as checked WGS84 points, on :mod:`~cropnav_gym.geo.geojson`,
  :mod:`~cropnav_gym.geo.shapefiles` and what they share (:mod:`~cropnav_gym.geo.files`);
- :mod:`~cropnav_gym.geo.episode`: an episode back to a GeoJSON map.
"""
