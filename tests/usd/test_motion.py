"""USD cameras' lens and shutter, and the motion of gprims over the shutter: read, built and rendered."""

from __future__ import annotations

import json

import mitsuba as mi
import numpy as np
import pytest

from whitted_plugin import usd
from whitted_plugin.cli.info import info_json, info_text
from whitted_plugin.integrators.motion import stratum_times

CAMERA = '''
def Camera "cam"
{{
    float focalLength = {focal}
    float horizontalAperture = 36
    float verticalAperture = 9
    float fStop = {fstop}
    float focusDistance = {focus}
    double shutter:open = {open}
    double shutter:close = {close}
    double3 xformOp:translate = (0, 0, 10)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
'''

BALL = '''
def Sphere "ball"
{
    double radius = 1
    double3 xformOp:translate.timeSamples = { 1: (-4, 0, 0), 3: (4, 0, 0) }
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
'''

SPIN = '''
def Xform "spin"
{
    float xformOp:rotateZ.timeSamples = { 1: 0, 3: 90 }
    uniform token[] xformOpOrder = ["xformOp:rotateZ"]
    def Mesh "bar"
    {
        point3f[] points = [(-1, -0.2, 0), (1, -0.2, 0), (1, 0.2, 0), (-1, 0.2, 0)]
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        uniform token subdivisionScheme = "none"
    }
}
'''

WAVE = '''
def Mesh "wave"
{
    point3f[] points.timeSamples = {
        1: [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)],
        3: [(-1, -1, 0), (3, -1, 0), (3, 1, 1), (-1, 1, 0)] }
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    uniform token subdivisionScheme = "none"
}
'''

ANIMATED = "    startTimeCode = 1\n    endTimeCode = 3\n"


def camera(focal=50, fstop=0, focus=0, open=0, close=0) -> str:
    return CAMERA.format(focal=focal, fstop=fstop, focus=focus, open=open, close=close)


# --- the lens --------------------------------------------------------------------------------------

@pytest.mark.parametrize("mpu", [1.0, 0.01])
def test_fstop_and_focus_distance_make_a_thin_lens_in_metres(write_usda, mpu):
    spec = usd.read(write_usda("dof.usda", camera(focal=50, fstop=2.5, focus=8), mpu=mpu))
    c = spec.camera
    # focalLength is in tenths of a scene unit: radius = focalLength / (2 fStop) = 10 units / 10 ...
    assert c.aperture_radius == pytest.approx(50 / 10 * mpu / (2 * 2.5))
    assert c.focus_distance == pytest.approx(8 * mpu)
    assert not spec.report.warnings
    sensor = usd.scene_dict(spec)["sensor"]
    assert sensor["type"] == "thinlens"
    assert sensor["aperture_radius"] == pytest.approx(c.aperture_radius)
    assert sensor["focus_distance"] == pytest.approx(c.focus_distance)


def test_a_zero_fstop_is_a_pinhole_and_a_missing_focus_distance_a_warning(write_usda):
    assert usd.scene_dict(write_usda("pin.usda", camera()))["sensor"]["type"] == "perspective"
    spec = usd.read(write_usda("nofocus.usda", camera(fstop=2, focus=0)))
    assert spec.camera.aperture_radius == 0
    assert [w.kind for w in spec.report.warnings] == ["camera"]
    assert "/cam" in spec.report.warnings[0].prim and "focusDistance" in spec.report.warnings[0].message


def test_the_thin_lens_image_of_a_usd_camera_is_mitsubas_thinlens_image(write_usda):
    path = write_usda("dofball.usda", camera(fstop=1.4, focus=4) + BALL.replace(".timeSamples", "").replace(
        "{ 1: (-4, 0, 0), 3: (4, 0, 0) }", "(0, 0, 0)"))
    scene = usd.load_scene(path, resolution=(24, 6), integrator={"type": "whitted", "aa": "jitter"})
    assert "ThinLens" in str(scene.sensors()[0])
    params = mi.traverse(scene)
    assert float(params["sensor.aperture_radius"][0]) == pytest.approx(50 / 10 / (2 * 1.4), rel=1e-6)
    assert float(params["sensor.focus_distance"][0]) == pytest.approx(4.0)


# --- the shutter and what moves ------------------------------------------------------------------------

def test_a_sphere_moving_in_the_shutter_is_read_at_its_knots(write_usda):
    path = write_usda("ball.usda", camera(open=-0.5, close=0.5) + BALL, header=ANIMATED)
    spec = usd.read(path, frame=2)
    assert spec.camera.shutter == (-0.5, 0.5)
    (track,) = spec.motion.tracks
    assert track.key == "ball.to_world" and track.prim == "/ball"
    assert track.times[0] == 0 and track.times[-1] == 1
    # each knot is the stage itself read at that time (frame 2 + shutter fraction)
    for u, m in zip(track.times[::4], track.values[::4], strict=True):
        static = usd.read(path, frame=1.5 + u).spheres[0]
        assert m[:3, 3] == pytest.approx(static.center)
        assert np.diag(m)[:3] == pytest.approx([static.radius] * 3)


def test_a_closed_shutter_or_a_still_stage_has_no_motion(write_usda):
    assert usd.read(write_usda("closed.usda", camera() + BALL, header=ANIMATED), frame=2).motion is None
    still = BALL.replace(".timeSamples", "").replace("{ 1: (-4, 0, 0), 3: (4, 0, 0) }", "(0, 0, 0)")
    assert usd.read(write_usda("still.usda", camera(open=0, close=1) + still, header=ANIMATED), frame=2).motion is None
    spec = usd.read(write_usda("back.usda", camera(open=0.5, close=0.2) + BALL, header=ANIMATED), frame=2)
    assert spec.motion is None and any("shutter" in w.message for w in spec.report.warnings)


def test_a_rotating_mesh_and_a_deforming_mesh_are_read_as_vertex_positions(write_usda):
    path = write_usda("meshes.usda", camera(open=0, close=1) + SPIN + WAVE, header=ANIMATED)
    spec = usd.read(path, frame=1)
    keys = {t.key: t for t in spec.motion.tracks}
    assert set(keys) == {"spin_bar.vertex_positions", "wave.vertex_positions"}
    spin, wave = keys["spin_bar.vertex_positions"], keys["wave.vertex_positions"]
    assert len(spin.times) == 17  # the shutter's ends and 16 steps: a rotation is followed closely
    assert list(wave.times) == [0.0, 1.0]  # points interpolate linearly: the authored samples suffice
    def static(name, u):
        return next(m for m in usd.read(path, frame=1 + u).meshes if m.name == name).positions

    for track, name in ((spin, "spin_bar"), (wave, "wave")):
        for u, values in zip(track.times, track.values, strict=True):
            assert values == pytest.approx(static(name, u), abs=1e-5)
    # between knots the renderer interpolates linearly, as USD interpolates points
    assert (wave.values[0] + wave.values[1]) / 2 == pytest.approx(static("wave", 0.5), abs=1e-5)


def test_info_reports_the_lens_the_shutter_and_the_moving_prims(write_usda):
    path = write_usda("info.usda", camera(fstop=2, focus=10, open=-0.25, close=0.25) + BALL + SPIN,
                      header=ANIMATED)
    spec = usd.read(path, frame=2)
    text = info_text(spec)
    assert "/cam: perspective, thin lens, aperture radius 1.25 m, focus 10 m, shutter -0.25 .. 0.25" in text
    assert "moving prims (2):\n  /ball (to_world)\n  /spin/bar (vertex_positions)" in text
    j = json.loads(json.dumps(info_json(spec)))
    assert j["camera"]["aperture_radius"] == pytest.approx(1.25) and j["camera"]["shutter"] == [-0.25, 0.25]
    assert j["motion"]["prims"] == ["/ball", "/spin/bar"]


STRATA = 4  # time strata of the blur tests


def assert_blur_is_the_mean_of_stills(write_usda, name: str, body: str) -> None:
    """The stage rendered moving (:data:`STRATA` time strata) against the mean of the same stage with a closed
    shutter read at each stratum's time: equal within noise, and unlike the first still."""
    moving = write_usda(f"{name}.usda", body, header=ANIMATED)
    integrator = {"type": "whitted", "aa": "jitter", "aa_grid": 4, "time_samples": STRATA}
    scene = usd.load_scene(moving, frame=1, resolution=(40, 10), integrator=integrator)
    assert scene.integrator().motion is not None
    ours = np.array(mi.render(scene, spp=4, seed=0))[..., :3]
    again = np.array(mi.render(scene, spp=4, seed=1))[..., :3]
    still = write_usda(f"{name}_still.usda", body.replace("double shutter:close = 1", "double shutter:close = 0"),
                       header=ANIMATED)
    statics = [np.array(mi.render(usd.load_scene(still, frame=1 + u, resolution=(40, 10), integrator=integrator),
                                  spp=4))[..., :3] for u in stratum_times(STRATA)]
    ref = np.mean(statics, axis=0)
    noise = np.abs(ours - again).mean() / np.sqrt(2)
    print(f"{name}: |moving - mean of statics| {np.abs(ours - ref).mean():.5f}, noise {noise:.5f}, "
          f"|moving - first static| {np.abs(ours - statics[0]).mean():.5f}")
    assert np.abs(ours - ref).mean() < 1.3 * noise
    assert np.abs(ours - statics[0]).mean() > 5 * noise


def test_a_usd_sphere_blurs_as_the_mean_of_the_stage_read_at_the_stratum_times(write_usda):
    """The stage rendered with its shutter open against the same stage read (shutter closed) at
    each stratum's time and rendered still: the mean of those images, within noise."""
    body = '''
def Camera "cam"
{
    token projection = "orthographic"
    float horizontalAperture = 100
    float verticalAperture = 25
    double shutter:open = 0
    double shutter:close = 1
    double3 xformOp:translate = (0, 0, 10)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def DistantLight "sun"
{
    float inputs:intensity = 3
}
''' + BALL
    assert_blur_is_the_mean_of_stills(write_usda, "moving", body)


def test_a_spinning_usd_mesh_sweeps_its_area_and_the_scene_is_put_back(write_usda):
    """A bar turning about the view axis in the shutter: its time-averaged coverage (alpha) covers
    the same area as the still bar (a rotation keeps area), spread over a fan; afterwards the mesh's
    vertices are the frame's again."""
    body = camera(open=0, close=1) + SPIN.replace("(-1, -0.2, 0), (1, -0.2, 0), (1, 0.2, 0), (-1, 0.2, 0)",
                                                  "(-0.8, -0.3, 0), (0.8, -0.3, 0), (0.8, 0.3, 0), (-0.8, 0.3, 0)")
    body += 'def DistantLight "sun"\n{\n    float inputs:intensity = 3\n}\n'  # no default dome: alpha is coverage
    kw = {"frame": 1, "resolution": (64, 16), "film": {"pixel_format": "rgba"},
          "integrator": {"type": "whitted", "aa": "jitter", "aa_grid": 4, "time_samples": 8}}
    scene = usd.load_scene(write_usda("spin.usda", body, header=ANIMATED), **kw)
    closed = body.replace("double shutter:close = 1", "double shutter:close = 0")
    still = usd.load_scene(write_usda("still.usda", closed, header=ANIMATED), **kw)
    frame_positions = np.array(mi.traverse(scene)["spin_bar.vertex_positions"])
    moving, fixed = (np.array(mi.render(s, spp=4))[..., 3] for s in (scene, still))
    assert moving.sum() == pytest.approx(fixed.sum(), rel=0.02)
    assert (moving > 0.02).sum() > 1.3 * (fixed > 0.02).sum()  # spread over more pixels
    assert np.array_equal(np.array(mi.traverse(scene)["spin_bar.vertex_positions"]), frame_positions)


def test_a_moving_camera_blurs_as_the_mean_of_the_stage_read_at_the_stratum_times(write_usda):
    """A camera panning past a still lit sphere: each stratum's camera rays leave from the camera at
    that stratum's time, so the image is the mean of the still stage read there (shutter closed,
    no motion code involved), within noise; info lists the camera among the moving prims."""
    body = '''
def Camera "cam"
{
    float focalLength = 35
    float horizontalAperture = 36
    float verticalAperture = 9
    double shutter:open = 0
    double shutter:close = 1
    double3 xformOp:translate.timeSamples = { 1: (-2, 0, 10), 3: (2, 0, 10) }
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def DistantLight "sun"
{
    float inputs:intensity = 3
}
def Sphere "ball"
{
    double radius = 1
}
'''
    moving = write_usda("pan.usda", body, header=ANIMATED)
    spec = usd.read(moving, frame=1)
    assert [t.key for t in spec.motion.tracks] == ["sensor.to_world"] and spec.motion.prims == ["/cam"]
    assert not [w for w in spec.report.warnings if w.kind == "motion"]
    assert "moving prims (1):\n  /cam (to_world)" in info_text(spec)
    assert_blur_is_the_mean_of_stills(write_usda, "pan", body)


def test_moving_lights_blur_as_the_mean_of_the_stage_read_at_the_stratum_times(write_usda):
    """A point light, a sphere light and a distant light moving in the shutter over a still sphere
    and floor: each is read again at the knots (position, centre, direction), and the image is the
    mean of the still stage read at the stratum times, within noise."""
    body = camera(focal=35, open=0, close=1) + '''
def SphereLight "bulb"
{
    float inputs:intensity = 40
    bool treatAsPoint = 1
    double3 xformOp:translate.timeSamples = { 1: (-3, 2, 3), 3: (3, 2, 3) }
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def SphereLight "orb"
{
    float inputs:intensity = 200
    float inputs:radius = 0.2
    double3 xformOp:translate.timeSamples = { 1: (0, 3, 5), 3: (0, -3, 5) }
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def DistantLight "sun"
{
    float inputs:intensity = 1
    float xformOp:rotateY.timeSamples = { 1: -40, 3: 40 }
    uniform token[] xformOpOrder = ["xformOp:rotateY"]
}
def Sphere "ball"
{
    double radius = 1
}
def Cube "wall"
{
    double size = 1
    double3 xformOp:translate = (0, 0, -3)
    double3 xformOp:scale = (20, 20, 1)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:scale"]
}
'''
    moving = write_usda("lights.usda", body, header=ANIMATED)
    spec = usd.read(moving, frame=1)
    assert {t.key for t in spec.motion.tracks} == {"bulb.position", "orb.to_world", "sun.to_world"}
    assert not [w for w in spec.report.warnings if w.kind == "motion"]
    assert_blur_is_the_mean_of_stills(write_usda, "lights", body)
