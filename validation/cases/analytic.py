"""Sphere cases with closed-form references (item 1 of issue 6).

Each case renders with samples at exactly known image positions (the pixel centre, or the centres
of an n x n grid of strata: Mitsuba's ``stratified`` sampler without jitter), and the closed form
is evaluated in float64 at the same positions. What remains is float32 rounding, so tolerances
are rounding bounds, and pixels where the answer is ill-conditioned (a ray grazing the silhouette,
a direction on an octant boundary of the environment, a point on the shadow's conic) are left
out and counted, with the margin stated.
"""

from __future__ import annotations

import math

import numpy as np

from .. import references as ref
from .. import render as R
from ..case import Case, Comparison, Outcome, Quality
from ..metrics import Metric, max_relative_error, mean_relative_error

ROUNDING = 1e-4  # relative to the image's peak: float32 (2^-24 per operation) over a few dozen operations
ROUNDING_BASIS = "float32 rounding: ~2^-24 per operation over a few dozen operations, relative to the peak"
GRAZING = 1e-3   # |discriminant| / R^2 below which a ray is too close to the silhouette to call


def _scene(camera, width, sampler, integrator, alpha=False, **shapes) -> dict:
    scene = {"type": "scene", "integrator": integrator,
             "sensor": R.sensor(camera, width, width, sampler, alpha=alpha)}
    scene.update(shapes)
    return scene


def _excluded_metric(excluded: np.ndarray, why: str) -> Metric:
    return Metric("pixels left out", float(np.sum(excluded)), None, "info", why, "px")


# -- 1a. Lambertian sphere, orthographic, directional light --------------------------------------

SUN_DIR = ref.normalize(np.array([-0.45, -0.5, 0.74]))  # direction the light travels


def ortho_diffuse(q: Quality) -> Outcome:
    cam = ref.Camera(origin=(0, 0, -5), target=(0, 0, 0), half_width=1.25)
    rho, E = np.array([0.8, 0.6, 0.3]), np.array([2.0, 1.5, 1.0])
    scene = _scene(cam, q.res, R.centre_sampler(), {"type": "whitted", "max_depth": 2},
                   ball={"type": "sphere", "radius": 1.0, "bsdf": {"type": "diffuse", "reflectance": R.rgb(rho)}},
                   sun={"type": "directional", "direction": SUN_DIR.tolist(), "irradiance": R.rgb(E)})
    img = R.render(scene, spp=1)
    o, d = cam.rays(q.res, q.res)
    o, d = o[:, :, 0], d[:, :, 0]
    hit = ref.intersect_sphere(o, d, (0, 0, 0), 1.0)
    l = -SUN_DIR
    # A convex body shadows itself exactly where n.l < 0, which max(0, n.l) already is.
    expect = np.where(hit.hit[..., None], ref.lambert(rho, E, hit.n, l), 0.0)
    excluded = np.abs(hit.disc) < GRAZING
    keep = ~excluded[..., None].repeat(3, axis=2)
    peak = float(np.max(rho * E / math.pi))
    err = max_relative_error(img.rgb, expect, keep, 1e-2 * peak)
    return Outcome(
        metrics=[
            Metric("max |L - rho/pi E cos| / max(L, 1% peak)", err, ROUNDING, "<=", ROUNDING_BASIS),
            Metric("mean relative error", mean_relative_error(img.rgb[~excluded], expect[~excluded]),
                   ROUNDING, "<=", ROUNDING_BASIS),
            _excluded_metric(excluded, f"rays within |disc|/R^2 < {GRAZING} of the silhouette"),
        ],
        comparisons=[Comparison("radiance (physical units)", img.rgb, expect, excluded=excluded,
                                reference_label="rho/pi E max(0, n.l)")])


# -- 1b. The seed's model: ambient, diffuse and Phong highlight ----------------------------------

def ortho_classic(q: Quality) -> Outcome:
    cam = ref.Camera(origin=(0, 0, -5), target=(0, 0, 0), half_width=1.25)
    c_r, c_a, c_l, p = np.array([0.7, 0.35, 0.2]), np.array([0.1, 0.1, 0.15]), np.array([0.9, 0.9, 0.9]), 40.0
    c_p = np.full(3, 1.0 - c_r.max())  # the seed's rule for the highlight colour (the BSDF's default)
    sun = ref.normalize(np.array([-0.35, -0.45, 0.82]))
    scene = _scene(cam, q.res, R.centre_sampler(),
                   {"type": "whitted", "max_depth": 2, "shading": "classic", "ambient": c_a.tolist()},
                   ball={"type": "sphere", "radius": 1.0,
                         "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": R.rgb(c_r), "exponent": p}},
                   sun={"type": "directional", "direction": sun.tolist(), "irradiance": R.rgb(c_l)})
    img = R.render(scene, spp=1)
    o, d = cam.rays(q.res, q.res)
    o, d = o[:, :, 0], d[:, :, 0]
    hit = ref.intersect_sphere(o, d, (0, 0, 0), 1.0)
    l = np.broadcast_to(-sun, d.shape)
    lit = ref.dot(hit.n, l) > 0  # convex: the shadow ray of a point facing away enters the sphere
    full = ref.seed_shading(c_r, c_a, c_l, c_p, p, hit.n, l, d, lit)
    expect = np.where(hit.hit[..., None], full, 0.0)
    base = np.where(hit.hit[..., None], ref.seed_shading(c_r, c_a, c_l, 0.0 * c_p, p, hit.n, l, d, lit), 0.0)
    excluded = np.abs(hit.disc) < GRAZING
    keep = ~excluded[..., None].repeat(3, axis=2)
    peak_value = float(np.max(c_r * c_a + c_r * c_l + c_l * c_p))
    err = max_relative_error(img.rgb, expect, keep, 1e-2 * peak_value)

    # The highlight peaks where n = h = normalize(l - d): at the sphere point c + R h.
    h = ref.normalize(-sun - cam.frame[2])
    peak_px = cam.pixel_of(h * 1.0, q.res, q.res)
    hl = ref.dot(img.rgb - base, np.ones(3)) / 3.0  # the rendered Phong term, diffuse and ambient removed
    hl = np.where(excluded, 0.0, hl)
    row, col = np.unravel_index(np.argmax(hl), hl.shape)
    dist = float(math.hypot(col + 0.5 - peak_px[0], row + 0.5 - peak_px[1]))
    peak_true = float(np.mean(c_l * c_p))
    hl_ref = np.where(excluded, 0.0, ref.dot(expect - base, np.ones(3)) / 3.0)
    sampled_gap = (peak_true - float(hl_ref.max())) / peak_true
    peak_err = (peak_true - float(hl.max())) / peak_true
    return Outcome(
        metrics=[
            Metric("max |c - seed formula| / max(c, 1% peak)", err, ROUNDING, "<=", ROUNDING_BASIS),
            Metric("highlight position: |argmax - projected n = h|", dist, 1.0, "<=",
                   "samples at pixel centres: the nearest centre is within 0.71 px of the peak, the "
                   "foreshortened lobe may favour a neighbour", "px"),
            Metric("highlight peak: (c_l c_p - max sampled) / c_l c_p", peak_err, -ROUNDING, "in",
                   "closed form: the peak is c_l c_p (h.n = 1); the best pixel centre reaches "
                   f"{1 - sampled_gap:.5f} of it", upper=sampled_gap + ROUNDING),
            _excluded_metric(excluded, f"rays within |disc|/R^2 < {GRAZING} of the silhouette"),
        ],
        comparisons=[Comparison("colour (seed's model, classic shading)", img.rgb, expect, excluded=excluded,
                                reference_label="c_r c_a + S (c_r c_l n.l + c_l c_p (h.n)^p)")],
        notes=[f"highlight predicted at pixel ({peak_px[0]:.2f}, {peak_px[1]:.2f}), rendered maximum at "
               f"pixel centre ({col + 0.5}, {row + 0.5})"])


# -- 1c. Perspective sphere: silhouette coverage and depth ----------------------------------------

PERSPECTIVE = ref.Camera(origin=(0, 0, 0), target=(0, 0, 1), fov_x=50.0)
OFF_AXIS = (0.7, 0.35, 4.0)  # off the optical axis, so the outline is a true ellipse, not a circle


def perspective_silhouette(q: Quality) -> Outcome:
    n = q.coverage_n
    scene = _scene(PERSPECTIVE, q.res, R.centre_sampler(n), {"type": "whitted", "max_depth": 1}, alpha=True,
                   ball={"type": "sphere", "center": list(OFF_AXIS), "radius": 1.0,
                         "bsdf": {"type": "diffuse"}})
    img = R.render(scene, spp=n * n)
    cov = img.channel("A")
    o, d = PERSPECTIVE.rays(q.res, q.res, ref.grid_offsets(n))
    hit = ref.intersect_sphere(o, d, OFF_AXIS, 1.0)
    expect = hit.hit.mean(axis=2)
    excluded = (np.abs(hit.disc) < 1e-5).any(axis=2)
    wrong = (np.abs(cov - expect) > 0.5 / (n * n)) & ~excluded
    # The projected outline: an ellipse on the image plane, area in pixels.
    conic = ref.sphere_silhouette_conic(PERSPECTIVE, OFF_AXIS, 1.0)
    area = ref.ellipse_area(conic) / PERSPECTIVE.pixel_area(q.res)
    # Bound on the grid count's error: the strata whose corners straddle the outline.
    corners = [(i / n, j / n) for j in range(n + 1) for i in range(n + 1)]
    oc, dc = PERSPECTIVE.rays(q.res, q.res, corners)
    inside = ref.intersect_sphere(oc, dc, OFF_AXIS, 1.0).hit.reshape(q.res, q.res, n + 1, n + 1)
    a, b, c, e = inside[:, :, :-1, :-1], inside[:, :, 1:, :-1], inside[:, :, :-1, 1:], inside[:, :, 1:, 1:]
    straddle = ~((a == b) & (b == c) & (c == e))
    bound = float(straddle.sum()) / (n * n)
    measured = float(cov.sum())
    return Outcome(
        metrics=[
            Metric(f"pixels whose {n}x{n}-grid coverage differs from the quadratic's", float(wrong.sum()), 0, "==",
                   "exact: the same sample positions, hit iff the discriminant >= 0"),
            Metric("|covered area - ellipse area| (pixels)", abs(measured - area), bound, "<=",
                   f"closed-form bound: the {int(straddle.sum())} grid strata the outline crosses", "px"),
            _excluded_metric(excluded, "pixels with a sample within |disc|/R^2 < 1e-5 of the outline"),
        ],
        comparisons=[Comparison(f"coverage ({n}x{n} grid)", cov, expect, scalar=True, excluded=excluded,
                                reference_label="fraction of grid rays hitting (quadratic)")],
        notes=[f"ellipse area {area:.3f} px (conic of the tangent cone), measured {measured:.3f} px"])


def perspective_depth(q: Quality) -> Outcome:
    scene = _scene(PERSPECTIVE, q.res, R.centre_sampler(), {"type": "whitted", "max_depth": 1, "aovs": "depth"},
                   ball={"type": "sphere", "center": list(OFF_AXIS), "radius": 1.0, "bsdf": {"type": "diffuse"}})
    img = R.render(scene, spp=1)
    depth = img.channel("depth.Z")
    o, d = PERSPECTIVE.rays(q.res, q.res)
    o, d = o[:, :, 0], d[:, :, 0]
    hit = ref.intersect_sphere(o, d, OFF_AXIS, 1.0)
    expect = np.where(hit.hit, hit.t, 0.0)
    excluded = np.abs(hit.disc) < 1e-5
    bound = ref.depth_error_bound(o, d, OFF_AXIS, 1.0) + np.abs(expect) * 2.0 ** -23  # + storing as float32
    ratio = np.where(excluded, 0.0, np.abs(depth - expect) / bound)
    rel = np.where(hit.hit & ~excluded, np.abs(depth - expect) / np.maximum(expect, 1e-9), 0.0)
    return Outcome(
        metrics=[
            Metric("max |depth - t| / float32 bound", float(ratio.max()), 1.0, "<=",
                   "first-order float32 rounding bound of the quadratic (16 ulp per term, growing as "
                   "1/sqrt(disc) towards the outline)"),
            Metric("max relative depth error", float(rel.max()), None, "info", "for reading"),
            _excluded_metric(excluded, "rays within |disc|/R^2 < 1e-5 of the outline"),
        ],
        comparisons=[Comparison("depth (ray distance from the eye)", depth, expect, scalar=True,
                                excluded=excluded, reference_label="t from the ray-sphere quadratic")])


# -- 1d. A sphere's shadow on a plane under a point light ----------------------------------------

def shadow_on_plane(q: Quality) -> Outcome:
    cam = ref.Camera(origin=(0, 3.5, -4.5), target=(0, 0.4, 0.3), fov_x=50.0)
    c, radius, half = np.array([0.0, 1.0, 0.0]), 0.6, 4.0
    light, I = np.array([1.2, 3.0, -0.4]), np.array([12.0, 12.0, 12.0])
    rho_f, rho_s = np.array([0.7, 0.7, 0.7]), np.array([0.3, 0.5, 0.8])
    scene = _scene(cam, q.res, R.centre_sampler(), {"type": "whitted", "max_depth": 2},
                   floor=R.plane_y0(half, {"type": "diffuse", "reflectance": R.rgb(rho_f)}),
                   ball={"type": "sphere", "center": c.tolist(), "radius": radius,
                         "bsdf": {"type": "diffuse", "reflectance": R.rgb(rho_s)}},
                   lamp={"type": "point", "position": light.tolist(), "intensity": R.rgb(I)})
    img = R.render(scene, spp=1)
    o, d = cam.rays(q.res, q.res)
    o, d = o[:, :, 0], d[:, :, 0]
    s = ref.intersect_sphere(o, d, c, radius)
    with np.errstate(divide="ignore", invalid="ignore"):
        tp = np.where(d[..., 1] < 0, -o[..., 1] / d[..., 1], np.inf)
    pp = o + d * np.where(np.isfinite(tp), tp, 0.0)[..., None]
    on_plane = np.isfinite(tp) & (np.abs(pp[..., 0]) <= half) & (np.abs(pp[..., 2]) <= half)
    plane_first = on_plane & (tp < s.t)
    sphere_first = s.hit & ~plane_first
    # The shadow: inside the conic of the light's tangent cone (the light is above the sphere,
    # the sphere above the plane, so the sphere always lies between a shadowed point and the light).
    conic = ref.shadow_conic(light, c, radius)
    cv = ref.conic_value(conic, pp[..., 0], pp[..., 2])
    w = c - light
    qv = pp - light
    shadowed = plane_first & (cv <= 0) & (ref.dot(qv, w) > 0)
    p = np.where(plane_first[..., None], pp, s.p)
    n = np.where(plane_first[..., None], np.array([0.0, 1.0, 0.0]), s.n)
    lv = light - p
    dist2 = ref.dot(lv, lv)
    l = ref.normalize(lv)
    rho = np.where(plane_first[..., None], rho_f, rho_s)
    E = np.where(shadowed, 0.0, 1.0)[..., None] * I / dist2[..., None]
    expect = rho / math.pi * E * np.maximum(ref.dot(n, l), 0.0)[..., None]
    expect = np.where((plane_first | sphere_first)[..., None], expect, 0.0)
    near_conic = plane_first & (np.abs(cv) / (ref.dot(qv, qv) * ref.dot(w, w)) < 1e-4)
    near_edge = on_plane & (half - np.maximum(np.abs(pp[..., 0]), np.abs(pp[..., 2])) < 1e-3)
    excluded = near_conic | near_edge | (np.abs(s.disc) < GRAZING)
    keep = ~excluded[..., None].repeat(3, axis=2)
    peak = float(expect.max())
    err = max_relative_error(img.rgb, expect, keep, 1e-2 * peak)
    dark = img.rgb.max(axis=2) <= 1e-7
    wrong = plane_first & ~excluded & (dark != shadowed)
    return Outcome(
        metrics=[
            Metric("max |L - rho/pi I/r^2 cos S| / max(L, 1% peak)", err, ROUNDING, "<=", ROUNDING_BASIS),
            Metric("plane pixels lit/shadowed against the conic", float(wrong.sum()), 0, "==",
                   "exact: the shadow is the inside of the light's tangent cone cut by the plane"),
            Metric("shadowed plane pixels", float((dark & plane_first).sum()), None, "info",
                   f"the conic predicts {int(shadowed.sum())}", "px"),
            _excluded_metric(excluded, "pixels within 1e-4 (relative) of the conic, 1e-3 of the plane's "
                                       f"edge, or |disc|/R^2 < {GRAZING} of the sphere's outline"),
        ],
        comparisons=[Comparison("radiance with the sphere's shadow", img.rgb, expect, excluded=excluded,
                                reference_label="Lambert under the point light, shadow from the conic")])


# -- 1e. Mirror sphere in an environment of known colours ----------------------------------------

ENV_W, ENV_H = 256, 128


def _env_check() -> tuple[dict, Metric]:
    env = R.envmap(ref.octant_envmap(ENV_W, ENV_H))
    probe = ref.normalize(np.random.default_rng(7).normal(size=(256, 3)))
    ok = ~ref.envmap_margin(probe, ENV_W, ENV_H)
    seen = R.envmap_probe(env, probe[ok])
    err = float(np.abs(seen - ref.octant_colour(probe[ok])).max())
    return env, Metric("envmap parametrisation check (Mitsuba's envmap at 256 directions)", err, 1e-5, "<=",
                       "exact: texels away from octant planes hold one colour")


def mirror_sphere(q: Quality) -> Outcome:
    cam = ref.Camera(origin=(0.3, 0.6, -4.0), target=(0, 0, 0), fov_x=45.0)
    env, env_metric = _env_check()
    scene = _scene(cam, q.res, R.centre_sampler(), {"type": "whitted", "max_depth": 3},
                   ball={"type": "sphere", "radius": 1.0,
                         "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": 0.0,
                                  "specular_reflectance": 0.0, "reflectivity": 1.0}},
                   sky=env)
    img = R.render(scene, spp=1)
    o, d = cam.rays(q.res, q.res)
    o, d = o[:, :, 0], d[:, :, 0]
    hit = ref.intersect_sphere(o, d, (0, 0, 0), 1.0)
    final = np.where(hit.hit[..., None], ref.reflect(d, hit.n), d)
    expect = ref.octant_colour(final)
    excluded = ref.envmap_margin(final, ENV_W, ENV_H) | (np.abs(hit.disc) < GRAZING)
    wrong = (np.abs(img.rgb - expect).max(axis=2) > 1e-3) & ~excluded
    return Outcome(
        metrics=[
            env_metric,
            Metric("pixels whose colour is not the octant of r = d - 2(d.n)n", float(wrong.sum()), 0, "==",
                   "exact: one colour per octant; directions within 1.5 texels of an octant plane left out"),
            Metric("mean relative error (compared pixels)",
                   mean_relative_error(img.rgb[~excluded], expect[~excluded]), ROUNDING, "<=", ROUNDING_BASIS),
            _excluded_metric(excluded, "reflected direction within 1.5 texels of an octant plane or pole, "
                                       f"or |disc|/R^2 < {GRAZING}"),
        ],
        comparisons=[Comparison("mirror sphere (reflectivity 1)", img.rgb, expect, excluded=excluded,
                                reference_label="octant colour of the reflected direction")])


# -- 1f. Glass sphere and air bubble against a distant backdrop ----------------------------------

def _glass(q: Quality, eta: float, title: str) -> tuple[Outcome, np.ndarray, np.ndarray, ref.Camera]:
    cam = ref.Camera(origin=(-1.6, 1.3, -4.5), target=(0, 0, 0), half_width=1.3)
    env, env_metric = _env_check()
    scene = _scene(cam, q.res, R.centre_sampler(), {"type": "whitted", "max_depth": 8, "aovs": "rays"},
                   ball={"type": "sphere", "radius": 1.0,
                         "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": 0.0, "specular_reflectance": 0.0,
                                  "transmittance": 1.0, "eta": eta}},
                   sky=env)
    img = R.render(scene, spp=1)
    o, d = cam.rays(q.res, q.res)
    o, d = o[:, :, 0], d[:, :, 0]
    hit = ref.intersect_sphere(o, d, (0, 0, 0), 1.0)
    path = ref.trace_glass_sphere(o, d, (0, 0, 0), 1.0, eta)
    expect = ref.octant_colour(path.direction)
    excluded = ref.envmap_margin(path.direction, ENV_W, ENV_H) | (np.abs(hit.disc) < GRAZING) | (path.min_abs_k < 1e-3)
    wrong = (np.abs(img.rgb - expect).max(axis=2) > 1e-3) & ~excluded
    rays = img.channel("rays.count")
    topo_excl = (np.abs(hit.disc) < GRAZING) | (path.min_abs_k < 1e-3)
    wrong_rays = (rays != path.segments) & ~topo_excl
    out = Outcome(
        metrics=[
            env_metric,
            Metric("pixels whose colour is not the octant of the exit direction", float(wrong.sum()), 0, "==",
                   "exact: Snell at both surfaces per pixel; directions within 1.5 texels of an octant plane left out"),
            Metric("pixels whose ray count differs from the ray chain's", float(wrong_rays.sum()), 0, "==",
                   "exact: 1 ray on a miss, 2 under total internal reflection at entry, 3 through"),
            _excluded_metric(excluded, f"exit direction near an octant plane, |disc|/R^2 < {GRAZING}, or "
                                       "|k| < 1e-3 (Snell's k at a TIR boundary)"),
        ],
        comparisons=[
            Comparison(title, img.rgb, expect, excluded=excluded,
                       reference_label="octant colour of the exit direction (Snell)"),
            Comparison("rays per pixel", rays, path.segments.astype(np.float32), scalar=True, excluded=topo_excl,
                       reference_label="segments of the closed-form ray chain")])
    return out, rays, topo_excl, cam


def glass_sphere(q: Quality) -> Outcome:
    out, _, _, _ = _glass(q, 1.5, "glass sphere, eta 1.5 (refraction in and out)")
    return out


def glass_bubble(q: Quality) -> Outcome:
    eta = 1.0 / 1.5
    out, rays, _topo_excl, cam = _glass(q, eta, "air bubble, eta 1/1.5 (total internal reflection ring)")
    # Orthographic view: the ring is the annulus eta R < b < R around the sphere's image.
    centre = cam.pixel_of(np.zeros(3), q.res, q.res)
    px = 2.0 * cam.half_width / q.res
    area = math.pi * (1.0 - eta * eta) / px ** 2
    ring = float(np.sum(rays == 2))
    jj, ii = np.meshgrid(np.arange(q.res) + 0.5, np.arange(q.res) + 0.5)
    b = np.hypot(jj - centre[0], ii - centre[1])
    half_diag = math.sqrt(0.5)
    bound = float(np.sum((np.abs(b - 1.0 / px) < half_diag) | (np.abs(b - eta / px) < half_diag)))
    out.metrics.insert(3, Metric("|TIR ring pixels - annulus area pi R^2 (1 - eta^2)|", abs(ring - area), bound, "<=",
                                 f"closed-form bound: the {int(bound)} pixels within half a diagonal of the "
                                 "ring's two circles", "px"))
    out.notes.append(f"TIR ring: {int(ring)} pixels rendered, annulus area {area:.1f} px")
    return out


CASES = [
    Case("sphere_diffuse_ortho", "closed form",
         "Orthographic Lambertian sphere under a directional light, physical shading: L = rho/pi E max(0, n.l) at "
         "each pixel centre. Tolerance: float32 rounding.", ortho_diffuse),
    Case("sphere_classic_phong", "closed form",
         "The same sphere in classic shading with ambient and a Phong highlight (the seed's formula, c_p = 1 - max "
         "c_r); also the highlight's position (n = h = normalize(l - d)) and peak (c_l c_p).", ortho_classic),
    Case("sphere_silhouette", "closed form",
         "Perspective sphere off the optical axis: per-pixel coverage on an n x n grid of rays against the "
         "quadratic's discriminant, and the covered area against the tangent cone's ellipse.",
         perspective_silhouette),
    Case("sphere_depth", "closed form",
         "Perspective sphere: the depth AOV (ray distance) at each pixel centre against the ray-sphere quadratic, "
         "within its float32 rounding bound.", perspective_depth),
    Case("sphere_shadow", "closed form",
         "A sphere above a plane under a point light: Lambert with I/r^2 everywhere, and the shadow's boundary "
         "against the conic of the light's tangent cone.", shadow_on_plane),
    Case("mirror_sphere_env", "closed form",
         "A perfect mirror sphere in an environment with one colour per octant: each pixel must show the octant "
         "of r = d - 2(d.n)n.", mirror_sphere),
    Case("glass_sphere_snell", "closed form",
         "A glass sphere (eta 1.5, transmittance 1) against the octant environment: Snell through both surfaces per "
         "pixel; colour and rays per pixel.", glass_sphere),
    Case("glass_bubble_tir", "closed form",
         "An air bubble (eta 1/1.5): total internal reflection for impact parameters b > eta R, a ring whose area "
         "is pi R^2 (1 - eta^2); colour, rays per pixel and ring area.", glass_bubble),
]
