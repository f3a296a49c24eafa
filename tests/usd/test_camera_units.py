"""Camera, transforms and units: the depth AOV against the closed-form ray-sphere distance."""

from __future__ import annotations

import math

import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin import usd
from whitted_plugin.validation import references as ref

W, H = 40, 30
FOCAL, HAP = 50.0, 36.0  # tenths of a scene unit; only the ratio matters


def _scene(up: str, mpu: float) -> str:
    """Camera 5 m from a 1 m sphere centred 0.4 m to the camera's right and 0.2 m up."""
    k = 1 / mpu  # metres -> scene units
    if up == "Y":
        cam = f"double3 xformOp:translate = (0, 0, {5 * k})\n uniform token[] xformOpOrder = [\"xformOp:translate\"]"
        ball = f"({0.4 * k}, {0.2 * k}, 0)"
    else:  # Z-up: the camera turned +90 degrees about X looks down -Y... towards +Y from -Y
        cam = (f"double3 xformOp:translate = (0, {-5 * k}, 0)\n float xformOp:rotateX = 90\n"
               " uniform token[] xformOpOrder = [\"xformOp:translate\", \"xformOp:rotateX\"]")
        ball = f"({0.4 * k}, 0, {0.2 * k})"
    return f"""
def Camera "cam"
{{
    float focalLength = {FOCAL}
    float horizontalAperture = {HAP}
    float verticalAperture = {HAP * H / W}
    float2 clippingRange = ({0.001 * k}, {100 * k})
    {cam}
}}
def Sphere "ball"
{{
    double radius = {1 * k}
    double3 xformOp:translate = {ball}
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
def SphereLight "lamp"
{{
    bool treatAsPoint = 1
    bool inputs:normalize = 1
    float inputs:intensity = 10
}}
"""


# The camera in its own frame (+x right, +y up, looking down -z), as the validation's reference camera.
CAMERA = ref.Camera(origin=(0, 0, 0), target=(0, 0, -1), fov_x=math.degrees(2 * math.atan(HAP / (2 * FOCAL))))
BALL = (0.4, 0.2, -5.0)  # the sphere's centre in the camera's frame, in metres


def _expected_depth() -> tuple[np.ndarray, np.ndarray]:
    """Ray length from the camera to the sphere at each pixel centre (0 on a miss: the depth AOV is
    the distance from the camera), and its float32 rounding bound (the validation's)."""
    o, d = CAMERA.rays(W, H)
    o, d = o[:, :, 0], d[:, :, 0]
    hit = ref.intersect_sphere(o, d, BALL, 1.0)
    t = np.where(hit.hit, hit.t, 0.0)
    return t, ref.depth_error_bound(o, d, BALL, 1.0) + t * 2.0 ** -23  # + storing as float32


@pytest.mark.parametrize("up,mpu", [("Y", 1.0), ("Y", 0.01), ("Z", 1.0), ("Z", 0.01)])
def test_depth_aov_matches_ray_sphere_distance(write_usda, up, mpu):
    path = write_usda(f"sphere_{up}_{mpu}.usda", _scene(up, mpu), up=up, mpu=mpu)
    d = usd.scene_dict(path, resolution=(W, H), integrator={"type": "whitted", "aovs": "depth"})
    d["sensor"]["sampler"] = {"type": "stratified", "sample_count": 1, "jitter": False}  # pixel centres
    image = mi.render(mi.load_dict(d), spp=1).numpy()
    depth = image[..., -1]
    expected, bound = _expected_depth()
    hit = expected > 0
    assert hit.sum() > 200 and (~hit).sum() > 200  # the sphere is off-centre: handedness shows
    # float32 rounding of the quadratic (measured: 1.2 % of the bound, 1.7e-6 m, in every unit and up axis)
    assert (np.abs(depth[hit] - expected[hit]) <= bound[hit]).all()
    assert np.abs(depth[~hit]).max() == 0.0


def test_orthographic_window_and_offsets(write_usda):
    """Orthographic apertures are the window in tenths of a scene unit; offsets move it."""
    body = """
def Camera "cam"
{
    token projection = "orthographic"
    float horizontalAperture = 40
    float verticalAperture = 40
    float horizontalApertureOffset = 10
    double3 xformOp:translate = (0, 0, 500)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""
    path = write_usda("ortho.usda", body, mpu=0.01)
    d = usd.scene_dict(path, resolution=(10, 10))
    sensor = mi.load_dict(d["sensor"])
    ray, _ = sensor.sample_ray(0, 0, [0.5, 0.5], [0.5, 0.5])
    # Window 4 units = 0.04 m wide, centre shifted +1 unit = 0.01 m to the right.
    assert np.allclose(np.array(ray.o).ravel()[:2], [0.01, 0.0], atol=1e-6)
    ray, _ = sensor.sample_ray(0, 0, [1.0, 0.5], [0.5, 0.5])
    assert np.allclose(np.array(ray.o).ravel()[0], 0.03, atol=1e-6)
    assert np.allclose(np.array(ray.d).ravel(), [0, 0, -1], atol=1e-6)


def test_perspective_fov_from_apertures(write_usda):
    body = 'def Camera "cam"\n{\n float focalLength = 0.5\n float horizontalAperture = 0.36\n' \
           ' float verticalAperture = 0.24\n}\n'
    d = usd.scene_dict(write_usda("p.usda", body))
    assert math.isclose(d["sensor"]["fov"], math.degrees(2 * math.atan(0.36 / 1.0)), rel_tol=1e-6)
    assert (d["sensor"]["film"]["width"], d["sensor"]["film"]["height"]) == (640, 427)
