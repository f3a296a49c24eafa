"""The ``equirectangular`` sensor: a latitude-longitude panorama, as Blender's and Cycles' camera.

In the sensor frame (Mitsuba's: looking down +Z, +Y up, +X to the image's left) the film position
(x, y), x from the left and y from the top, looks along longitude
``lon = lon_min + x (lon_max - lon_min)`` and latitude ``lat = lat_max - y (lat_max - lat_min)``:

    d = (-cos(lat) sin(lon), sin(lat), cos(lat) cos(lon))

so the image centre looks forward, longitude +90 degrees to the right and latitude +90 straight up
(Cycles' ``equirectangular_range_to_direction`` with Blender's camera-to-world turn, measured
against Cycles in ``tests/blender/test_export_scenes.py``). Every ray starts at the sensor's origin,
``near_clip`` along its direction, and carries weight 1.
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

NAME = "equirectangular"


def define() -> type:
    """Define the sensor class for the active Mitsuba variant (plugin classes are per variant)."""

    class Equirectangular(mi.Sensor):
        r"""
        Equirectangular panorama (:monosp:`equirectangular`)
        ----------------------------------------------------

        .. pluginparameters::

         * - longitude_min, longitude_max
           - |float|
           - Longitude range in degrees, left to right edge of the image. (Default: -180, 180)
         * - latitude_min, latitude_max
           - |float|
           - Latitude range in degrees, bottom to top edge. (Default: -90, 90)
         * - to_world, near_clip, far_clip, film, sampler
           - as Mitsuba's ``perspective``
        """

        panoramic = True  # the Depth pass is the ray length, as Cycles writes it for panoramas

        def __init__(self, props: mi.Properties):
            super().__init__(props)
            self.lon = (dr.deg2rad(props.get("longitude_min", -180.0)), dr.deg2rad(props.get("longitude_max", 180.0)))
            self.lat = (dr.deg2rad(props.get("latitude_min", -90.0)), dr.deg2rad(props.get("latitude_max", 90.0)))
            self.near = props.get("near_clip", 1e-2)
            self.far = props.get("far_clip", 1e4)

        def _direction(self, pos: mi.Point2f) -> mi.Vector3f:
            lon = dr.fma(pos.x, self.lon[1] - self.lon[0], self.lon[0])
            lat = dr.fma(pos.y, self.lat[0] - self.lat[1], self.lat[1])
            s_lon, c_lon = dr.sincos(lon)
            s_lat, c_lat = dr.sincos(lat)
            return mi.Vector3f(-c_lat * s_lon, s_lat, c_lat * c_lon)

        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            wavelengths, weight = self.sample_wavelengths(dr.zeros(mi.SurfaceInteraction3f), sample1, active)
            to_world = self.world_transform()
            d = to_world @ self._direction(sample2)
            o = to_world @ mi.Point3f(0.0)
            ray = mi.Ray3f(o + d * self.near, d, self.far - self.near, time, wavelengths)
            return ray, weight

        def sample_ray_differential(self, time, sample1, sample2, sample3, active=True):
            ray, weight = self.sample_ray(time, sample1, sample2, sample3, active)
            out = mi.RayDifferential3f(ray)
            out.has_differentials = False
            return out, weight

        def bbox(self) -> mi.ScalarBoundingBox3f:
            p = self.world_transform() @ mi.ScalarPoint3f(0.0)
            return mi.ScalarBoundingBox3f(p, p)

        def to_string(self) -> str:
            return f"Equirectangular[lon={self.lon}, lat={self.lat}]"

    return Equirectangular
