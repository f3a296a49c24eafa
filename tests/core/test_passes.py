"""The integrator's pass AOVs (position, uv, emission, shape_index) and alpha with ``hide_emitters``,
against closed forms: camera rays from Mitsuba's own sensor meet a plane whose uv and emission are known."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

T = mi.ScalarTransform4f
W, H = 16, 12
EMIT = (1.0, 2.0, 3.0)


def quad(name: str, x0: float, x1: float, emitter: dict | None = None) -> mi.Mesh:
    """The rectangle x0..x1 by -1..1 in the plane z = 0, facing +z, with uv = ((x + 1) / 2, (y + 1) / 2)."""
    props = mi.Properties()
    props["bsdf"] = mi.load_dict({"type": "diffuse", "reflectance": 0.25})
    if emitter is not None:
        props["emitter"] = mi.load_dict(emitter)
    mesh = mi.Mesh(name, 4, 2, props=props, has_vertex_normals=False, has_vertex_texcoords=True)
    params = mi.traverse(mesh)
    xs = np.array([x0, x1, x1, x0])
    ys = np.array([-1.0, -1.0, 1.0, 1.0])
    params["vertex_positions"] = mi.Float(np.stack([xs, ys, np.zeros(4)], 1).ravel().astype(np.float32))
    params["faces"] = mi.UInt32([0, 1, 2, 0, 2, 3])
    params["vertex_texcoords"] = mi.Float(np.stack([(xs + 1) / 2, (ys + 1) / 2], 1).ravel().astype(np.float32))
    params.update()
    return mesh


def scene(aovs: str = "", hide: bool = False, env: bool = True, instance: bool = False, emit: bool = True,
          grid: int = 1) -> mi.Scene:
    """Two quads side by side (the left one emitting) seen from z = 2 with a border of background;
    with ``instance`` the right quad is an instance of a shape group."""
    d = {"type": "scene",
         "integrator": {"type": "whitted", "aovs": aovs, "hide_emitters": hide, "aa": "grid", "aa_grid": grid},
         "sensor": {"type": "perspective", "fov": 70,
                    "to_world": T().look_at(origin=[0.2, 0.1, 2], target=[0.2, 0.1, 0], up=[0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": W, "height": H, "rfilter": {"type": "box"},
                             "pixel_format": "rgba"}},
         "left": quad("left", -1.0, 0.0, {"type": "area", "radiance": {"type": "rgb", "value": EMIT}}
                      if emit else None),
         "light": {"type": "point", "position": [0, 0, 1.5], "intensity": 3.0}}
    if instance:
        d["group"] = {"type": "shapegroup", "right": quad("right", 0.0, 1.0)}
        d["right_instance"] = {"type": "instance", "shapegroup": {"type": "ref", "id": "group"}}
    else:
        d["right"] = quad("right", 0.0, 1.0)
    if env:
        d["sky"] = {"type": "constant", "radiance": 0.5}
    return mi.load_dict(d)


def channels(s: mi.Scene) -> dict[str, np.ndarray]:
    image = np.array(s.integrator().render(s, s.sensors()[0], seed=0, spp=1))
    names = ["R", "G", "B", "A", *s.integrator().aov_names()]
    return {n: image[..., i] for i, n in enumerate(names)}


def plane_hits(s: mi.Scene) -> tuple[np.ndarray, np.ndarray]:
    """Where each pixel centre's camera ray meets z = 0 (Mitsuba's sensor, the ray solved by hand),
    and whether that point lies on one of the quads."""
    sensor = s.sensors()[0]
    ys, xs = np.mgrid[0:H, 0:W]
    pos = mi.Point2f(((xs + 0.5) / W).ravel().astype(np.float32), ((ys + 0.5) / H).ravel().astype(np.float32))
    ray, _ = sensor.sample_ray(0.0, 0.0, pos, mi.Point2f(0.5))
    o = np.stack([np.array(c) for c in (ray.o.x, ray.o.y, ray.o.z)], -1)
    d = np.stack([np.array(c) for c in (ray.d.x, ray.d.y, ray.d.z)], -1)
    dr.eval()
    o = np.broadcast_to(o, d.shape)
    p = o + (-o[:, 2] / d[:, 2])[:, None] * d
    on = (np.abs(p[:, 0]) < 1) & (np.abs(p[:, 1]) < 1)
    return p.reshape(H, W, 3), on.reshape(H, W)


def test_position_and_uv_passes_are_the_plane_points_and_their_uv():
    s = scene("position,uv")
    c = channels(s)
    p, on = plane_hits(s)
    assert 0.3 < on.mean() < 0.9  # both the plane and the background are seen
    got_p = np.stack([c["position.X"], c["position.Y"], c["position.Z"]], -1)
    np.testing.assert_allclose(got_p[on], p[on], atol=2e-4)
    np.testing.assert_array_equal(got_p[~on], 0.0)
    np.testing.assert_allclose(c["uv.U"][on], (p[on, 0] + 1) / 2, atol=2e-4)
    np.testing.assert_allclose(c["uv.V"][on], (p[on, 1] + 1) / 2, atol=2e-4)
    np.testing.assert_array_equal(c["uv.A"], on.astype(np.float32))


def test_emission_pass_is_the_emitters_radiance_and_leaves_combined_bit_identical():
    plain = channels(scene(""))
    s = scene("emission")
    c = channels(s)
    p, on = plane_hits(s)
    left = on & (p[..., 0] < 0)
    got = np.stack([c["emission.R"], c["emission.G"], c["emission.B"]], -1)
    np.testing.assert_allclose(got[left], np.broadcast_to(EMIT, got[left].shape), rtol=1e-6)
    np.testing.assert_array_equal(got[~left], 0.0)  # the right quad and the environment emit nothing here
    for k in "RGBA":
        np.testing.assert_array_equal(c[k], plain[k])


@pytest.mark.parametrize("instance", [False, True], ids=["shapes", "instance"])
def test_shape_index_pass_names_the_shape_seen(instance):
    s = scene("shape_index", instance=instance)
    c = channels(s)
    p, on = plane_hits(s)
    ids = [sh.id() for sh in s.shapes()]
    right = "right_instance" if instance else "right"
    expected = np.where(p[..., 0] < 0, 1 + ids.index("left"), 1 + ids.index(right)) * on
    np.testing.assert_array_equal(c["shape_index.ID"], expected)


def test_hide_emitters_makes_alpha_the_coverage_as_mitsuba_does():
    s = scene("", hide=True)
    p, on = plane_hits(s)
    hidden = channels(s)
    np.testing.assert_array_equal(hidden["A"], on.astype(np.float32))
    np.testing.assert_array_equal(hidden["R"][~on], 0.0)  # no environment seen directly
    assert np.all(channels(scene("", hide=False))["A"] == 1.0)  # the environment is seen: opaque
    # The eye ray still sees the environment's light on the surfaces: the same as not hidden there.
    shown = channels(scene(""))
    right = on & (p[..., 0] > 0)
    np.testing.assert_array_equal(hidden["G"][right], shown["G"][right])
    # Mitsuba's own path integrator gives the same alpha (its samples are random in the pixel: the
    # mean). Without the emitting quad: path hides a directly seen emitting surface altogether (alpha
    # 0), where this integrator hides its emission only and keeps the surface, as Cycles' film does.
    plain = scene("", hide=True, emit=False, grid=8)
    ref = mi.load_dict({"type": "path", "hide_emitters": True, "max_depth": 2})
    ref_alpha = np.array(mi.render(plain, integrator=ref, spp=256))[..., 3]
    assert np.abs(ref_alpha - channels(plain)["A"]).max() < 0.15  # 256 random samples against 64 on a grid
    assert ref_alpha.mean() == pytest.approx(channels(plain)["A"].mean(), abs=0.01)
