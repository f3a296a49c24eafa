"""Properties of the breadth-first ray tree: compile work independent of depth, no acne on triangles."""

from __future__ import annotations

import drjit as dr
import mitsuba as mi
import numpy as np

from whitted_plugin.validation.references import Camera, intersect_sphere

from .reference_scenes import render_rgb

T = mi.ScalarTransform4f


def glass_scene(max_depth: int) -> mi.Scene:
    return mi.load_dict({
        "type": "scene", "integrator": {"type": "whitted", "max_depth": max_depth},
        "sensor": {"type": "perspective", "film": {"type": "hdrfilm", "width": 24, "height": 24}},
        "glass": {"type": "sphere", "center": [0, 0, 4], "bsdf": {"type": "dielectric"}},
        "wall": {"type": "rectangle", "to_world": T().translate([0, 0, 8]).rotate([0, 1, 0], 180).scale(5),
                 "bsdf": {"type": "diffuse"}},
        "light": {"type": "point", "position": [0, 3, 0], "intensity": 10.0},
    })


def distinct_kernels(max_depth: int) -> int:
    scene = glass_scene(max_depth)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()  # clear
        dr.eval(mi.render(scene, spp=1))
        return len({k["hash"] for k in dr.kernel_history() if "hash" in k})
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)


def test_the_number_of_distinct_kernels_does_not_grow_with_max_depth():
    # Every depth after the first runs the same code: a deeper tree launches more kernels, compiles none.
    assert distinct_kernels(16) == distinct_kernels(4)


def uv_sphere_mesh(n_theta=24, n_phi=48) -> mi.Mesh:
    """A flat-shaded triangle sphere of radius 1, built here (no Mitsuba sphere code involved)."""
    theta = np.linspace(0, np.pi, n_theta + 1)
    phi = np.linspace(0, 2 * np.pi, n_phi, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    v = np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    faces = []
    for i in range(n_theta):
        for j in range(n_phi):
            a, b = i * n_phi + j, i * n_phi + (j + 1) % n_phi
            c, d = a + n_phi, b + n_phi
            faces += [[a, b, c], [b, d, c]]  # counter-clockwise seen from outside: outward normals
    faces = np.array(faces, np.uint32)
    mesh = mi.Mesh("ball", len(v), len(faces), has_vertex_normals=False)
    params = mi.traverse(mesh)
    params["vertex_positions"] = v.astype(np.float32).ravel()
    params["faces"] = faces.ravel()
    params.update()
    return mesh


def test_triangles_show_no_self_shadowing_acne():
    mesh = uv_sphere_mesh()
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "whitted"},
        "sensor": {"type": "perspective", "fov": 30,
                   "to_world": T().look_at(origin=[0, 0, -5], target=[0, 0, 0], up=[0, 1, 0]),
                   "sampler": {"type": "stratified", "sample_count": 1, "jitter": False},
                   "film": {"type": "hdrfilm", "width": 64, "height": 64, "rfilter": {"type": "box"},
                            "pixel_format": "rgb"}},
        "ball": mesh,
        "sun": {"type": "directional", "direction": [0.0, 0.0, 1.0], "irradiance": 3.0},  # from behind the camera
    })
    img = render_rgb(scene, 1)[..., 0]
    hit = img > 0
    # Every pixel on the ball faces the light (it shines along the view direction), so none may be black:
    # compare with the silhouette of the unit sphere, shrunk by the tessellation's and a pixel's error.
    o, d = Camera(origin=(0, 0, -5), target=(0, 0, 0), fov_x=30).rays(64, 64)
    inside = intersect_sphere(o[:, :, 0], d[:, :, 0], (0, 0, 0), 0.9).hit
    assert inside.sum() > 800
    assert hit[inside].all(), f"{(~hit[inside]).sum()} black pixels on the lit triangle sphere"


def test_glass_triangle_mesh_refracts_like_the_analytic_glass_sphere(tmp_path):
    """Rays lost to self-intersection at triangle crossings would darken the mesh ball."""
    ply = tmp_path / "ball.ply"
    uv_sphere_mesh(64, 128).write_ply(str(ply))

    def scene(shape):
        return mi.load_dict({
            "type": "scene", "integrator": {"type": "whitted", "max_depth": 6},
            "sensor": {"type": "perspective", "fov": 30,
                       "to_world": T().look_at(origin=[0, 0, -5], target=[0, 0, 0], up=[0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": 48, "height": 48, "rfilter": {"type": "box"},
                                "pixel_format": "rgb"}},
            "ball": {**shape, "bsdf": {"type": "dielectric"}},
            "wall": {"type": "rectangle", "to_world": T().translate([0, 0, 3]).rotate([0, 1, 0], 180).scale(6),
                     "emitter": {"type": "area", "radiance": 1.0}},
        })

    mesh = render_rgb(scene({"type": "ply", "filename": str(ply), "face_normals": True}), 4)
    analytic = render_rgb(scene({"type": "sphere"}), 4)
    assert analytic.mean() > 0.5
    assert abs(mesh.mean() - analytic.mean()) / analytic.mean() < 0.02


def test_min_weight_drops_faint_branches_and_changes_the_image_by_under_one_percent_of_its_peak():
    exact = glass_scene(12)
    scene_cut = glass_scene(12)
    integrator_cut = mi.load_dict({"type": "whitted", "max_depth": 12, "min_weight": 1e-3})
    a = np.array(mi.render(exact, spp=4))
    b = np.array(mi.render(scene_cut, spp=4, integrator=integrator_cut))
    assert integrator_cut.last_ray_count < exact.integrator().last_ray_count
    assert np.abs(a - b).max() < 1e-2 * a.max()


def test_images_and_ray_counts_do_not_depend_on_the_dr_jit_thread_count():
    """Dr.Jit's worker threads flush denormal floats to zero and the calling thread does not, so a
    light term of denormal size must not decide whether a shadow ray is cast (it did: 4 rays and 12
    pixels, by 1.9e-38, differed at this size between one thread and two)."""
    from whitted_plugin.bench.common import classic_scene

    scene = classic_scene((128, 128), max_depth=1)
    threads = dr.thread_count()
    runs = []
    try:
        for count in (max(threads, 2), 1):
            dr.set_thread_count(count)
            runs.append((np.array(mi.render(scene, spp=1, seed=0)), scene.integrator().stats.rays))
    finally:
        dr.set_thread_count(threads)
    (many, rays_many), (one, rays_one) = runs
    assert rays_many == rays_one
    assert np.array_equal(many, one)
