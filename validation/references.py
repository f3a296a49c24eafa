"""Closed-form references in numpy, written from the geometry and optics alone.

Nothing here imports the renderer: cameras are pin-hole and parallel projections written from
their definitions, the ray-sphere hit is the seed's quadratic, refraction is Snell's law in vector
form, and an environment of known colours is a function of direction. All maths is in float64, so
the references are exact to far below the float32 precision of the images they are compared with.

Conventions: a camera is a frame (``left``, ``up``, ``forward``) at ``origin``. Pixel (row i,
column j) has image coordinates ``s = ((j + x) / W, (i + y) / H)`` for a sub-pixel offset
``(x, y)`` in [0, 1)^2; column 0 looks towards ``+left`` and row 0 towards ``+up`` (a camera that
looks along +z with +y up sees +x on the left of the image, as a person does).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

# -- vectors ---------------------------------------------------------------------------------------


def normalize(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def look_at_frame(origin, target, up) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right-handed viewing frame: ``forward`` towards the target, ``left = up x forward``."""
    f = normalize(np.asarray(target, float) - np.asarray(origin, float))
    left = normalize(np.cross(np.asarray(up, float), f))
    return left, np.cross(f, left), f


# -- cameras ---------------------------------------------------------------------------------------


@dataclass
class Camera:
    """A pin-hole (``fov_x`` in degrees) or parallel (``half_width``) camera; square pixels."""

    origin: tuple
    target: tuple
    up: tuple = (0.0, 1.0, 0.0)
    fov_x: float | None = None
    half_width: float | None = None
    near: float = 1e-3  # near clip plane: hits closer than it are ignored (rays still start at the eye)

    @property
    def frame(self):
        return look_at_frame(self.origin, self.target, self.up)

    def matrix(self) -> np.ndarray:
        """Camera-to-world matrix, columns (left, up, forward, origin), scaled for a parallel camera."""
        left, up, f = self.frame
        m = np.eye(4)
        s = 1.0 if self.half_width is None else self.half_width
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = left * s, up * s, f, self.origin
        return m

    def rays(self, width: int, height: int, offsets=((0.5, 0.5),)) -> tuple[np.ndarray, np.ndarray]:
        """Ray origins and unit directions, shape (H, W, K, 3) for K sub-pixel offsets."""
        left, up, f = self.frame
        off = np.asarray(offsets, float)
        sx = (np.arange(width)[None, :, None] + off[None, None, :, 0]) / width
        sy = (np.arange(height)[:, None, None] + off[None, None, :, 1]) / height
        a = (1.0 - 2.0 * sx)[..., None]  # +1 at the left edge, -1 at the right edge
        b = (1.0 - 2.0 * sy)[..., None] * (height / width)  # the same scale vertically (square pixels)
        o = np.asarray(self.origin, float)
        if self.half_width is None:
            tan = math.tan(math.radians(self.fov_x) / 2.0)
            d = normalize(f + a * tan * left + b * tan * up)
            return np.broadcast_to(o, d.shape).copy(), d
        h = self.half_width
        origin = o + a * h * left + b * h * up + self.near * f
        return origin, np.broadcast_to(f, origin.shape).copy()

    def pixel_of(self, p: np.ndarray, width: int, height: int) -> np.ndarray:
        """Image position (column, row) in pixel units (pixel centres at +0.5) of world point ``p``."""
        left, up, f = self.frame
        q = np.asarray(p, float) - np.asarray(self.origin, float)
        if self.half_width is None:
            tan = math.tan(math.radians(self.fov_x) / 2.0)
            a, b = dot(q, left) / (dot(q, f) * tan), dot(q, up) / (dot(q, f) * tan)
        else:
            a, b = dot(q, left) / self.half_width, dot(q, up) / self.half_width
        return np.stack([(1.0 - a) * width / 2.0, (1.0 - b * width / height) * height / 2.0], axis=-1)

    def pixel_area(self, width: int) -> float:
        """Area of one pixel on the plane at unit distance (pin-hole) or on the image plane (parallel)."""
        extent = 2.0 * (math.tan(math.radians(self.fov_x) / 2.0) if self.half_width is None else self.half_width)
        return (extent / width) ** 2


def grid_offsets(n: int) -> list[tuple[float, float]]:
    """Centres of an n x n grid of sub-pixel strata."""
    return [((i + 0.5) / n, (j + 0.5) / n) for j in range(n) for i in range(n)]


# -- the sphere ------------------------------------------------------------------------------------


@dataclass
class SphereHit:
    t: np.ndarray      # distance to the nearest hit in front of the origin (inf on a miss)
    disc: np.ndarray   # the quadratic's discriminant over R^2 (< 0: miss; ~0: grazing)
    hit: np.ndarray
    p: np.ndarray
    n: np.ndarray      # outward unit normal


def intersect_sphere(o: np.ndarray, d: np.ndarray, c, radius: float) -> SphereHit:
    """Nearest hit of the rays ``o + t d`` (unit ``d``) with a sphere: the seed's quadratic.

    (d.d) t^2 + 2 d.(o - c) t + (o - c).(o - c) - R^2 = 0, solved in the cancellation-free form
    q = -(b + sign(b) sqrt(disc)), t0 = q / a, t1 = c' / q; the nearest positive root wins.
    """
    oc = o - np.asarray(c, float)
    a = dot(d, d)
    b = dot(d, oc)
    cc = dot(oc, oc) - radius * radius
    disc = b * b - a * cc
    root = np.sqrt(np.maximum(disc, 0.0))
    q = -(b + np.where(b >= 0, root, -root))
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = q / a, np.where(q != 0, cc / q, -b / a)
    lo, hi = np.minimum(t0, t1), np.maximum(t0, t1)
    t = np.where(lo > 1e-9, lo, np.where(hi > 1e-9, hi, np.inf))
    hit = (disc >= 0) & np.isfinite(t)
    t = np.where(hit, t, np.inf)
    p = o + d * np.where(hit, t, 0.0)[..., None]
    return SphereHit(t, disc / (radius * radius), hit, p, normalize(p - np.asarray(c, float)))


def depth_error_bound(o: np.ndarray, d: np.ndarray, c, radius: float, ulps: float = 16.0) -> np.ndarray:
    """First-order float32 rounding bound on the hit distance of :func:`intersect_sphere`.

    The discriminant is the difference of terms of size ``b^2`` and ``|oc|^2``, each rounded to
    float32; its error reaches ``t`` through ``d sqrt(disc) = d disc / (2 sqrt(disc))``, so the
    bound grows as the ray grazes the sphere (``disc -> 0``).
    """
    eps = ulps * 2.0 ** -24
    oc = o - np.asarray(c, float)
    b, m = dot(d, oc), dot(oc, oc)
    disc = np.maximum(b * b - (m - radius * radius), 1e-30)
    return eps * (np.abs(b) + m + (b * b + m) / (2.0 * np.sqrt(disc)))


def ellipse_area(conic: np.ndarray) -> float:
    """Area of the ellipse ``[x, y, 1] C [x, y, 1]^T <= 0`` (C symmetric 3x3, A = C[:2, :2] positive definite)."""
    A, b, k = conic[:2, :2], conic[:2, 2], conic[2, 2]
    centre_value = k - b @ np.linalg.solve(A, b)
    return math.pi * -centre_value / math.sqrt(np.linalg.det(A))


def sphere_silhouette_conic(camera: Camera, c, radius: float) -> np.ndarray:
    """The sphere's outline on the pin-hole camera's plane at unit distance, as a conic matrix.

    A direction ``d = x left + y up + forward`` meets the sphere iff (d.w)^2 >= (d.d)(|w|^2 - R^2),
    w = c - eye (the cone tangent to the sphere); the boundary on the plane is an ellipse
    ``[x, y, 1] C [x, y, 1]^T = 0`` with ``C = (|w|^2 - R^2) I - w' w'^T`` in camera coordinates.
    """
    left, up, f = camera.frame
    w = np.asarray(c, float) - np.asarray(camera.origin, float)
    wc = np.array([dot(w, left), dot(w, up), dot(w, f)])
    return (dot(w, w) - radius * radius) * np.eye(3) - np.outer(wc, wc)


def shadow_conic(light, c, radius: float) -> np.ndarray:
    """The sphere's shadow on the plane y = 0 under a point light, as a conic in (x, z).

    A plane point p is shadowed iff the segment to the light meets the sphere, i.e. q = p - light
    lies in the cone of directions tangent to the sphere: (q.w)^2 >= |q|^2 (|w|^2 - R^2) with
    q.w > 0, w = c - light. With p = (x, 0, z) this is ``[x, z, 1] C [x, z, 1]^T <= 0``.
    """
    light = np.asarray(light, float)
    w = np.asarray(c, float) - light
    M = (dot(w, w) - radius * radius) * np.eye(3) - np.outer(w, w)  # q^T M q <= 0 inside the cone
    # q = P [x, z, 1] with P mapping plane coordinates to q = (x - lx, -ly, z - lz).
    P = np.array([[1.0, 0.0, -light[0]], [0.0, 0.0, -light[1]], [0.0, 1.0, -light[2]]])
    return P.T @ M @ P


def conic_value(conic: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    v = np.stack([x, y, np.ones_like(x)], axis=-1)
    return np.einsum("...i,ij,...j->...", v, conic, v)


# -- optics ----------------------------------------------------------------------------------------


def reflect(d: np.ndarray, n: np.ndarray) -> np.ndarray:
    """r = d - 2 (d.n) n."""
    return d - 2.0 * dot(d, n)[..., None] * n


def refract(d: np.ndarray, n: np.ndarray, eta: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Snell's law for unit ``d`` onto unit ``n`` facing the ray (d.n < 0), ``eta = n_i / n_t``.

    t = eta d + (eta cos_i - sqrt(k)) n with cos_i = -d.n and k = 1 - eta^2 (1 - cos_i^2); k < 0 is
    total internal reflection. Returns (t, k).
    """
    eta = np.asarray(eta, float)
    cos_i = -dot(d, n)
    k = 1.0 - eta * eta * (1.0 - cos_i * cos_i)
    t = eta[..., None] * d + (eta * cos_i - np.sqrt(np.maximum(k, 0.0)))[..., None] * n
    return normalize(t), k


@dataclass
class GlassPath:
    direction: np.ndarray  # direction of the ray that finally leaves (or misses) the sphere
    segments: np.ndarray   # rays in the chain: 1 miss, 2 reflected at entry (TIR), 3 through, ...
    entry_k: np.ndarray    # Snell's k at the entry point (TIR where < 0)
    min_abs_k: np.ndarray  # the smallest |k| met along the chain (how close to a TIR boundary)


def trace_glass_sphere(o, d, c, radius: float, eta: float, max_segments: int = 8) -> GlassPath:
    """Follow eye rays through a sphere of relative index ``eta`` (inside over outside).

    The surface has no mirror weight and transmittance 1 in constant mode: a ray refracts where
    Snell allows and is reflected entirely (weight k_s + k_t = 1) under total internal reflection.
    The per-interface radiance factors (n_i/n_t)^2 multiply to 1 over a closed chain, so the
    colour is the environment seen along the final direction.
    """
    first = intersect_sphere(o, d, c, radius)
    direction = d.copy()
    segments = np.ones(d.shape[:-1], int)
    min_k = np.full(d.shape[:-1], np.inf)
    entry_k = np.full(d.shape[:-1], np.inf)
    idx = np.nonzero(first.hit)
    if not len(idx[0]):
        return GlassPath(direction, segments, entry_k, min_k)
    p, n, dd = first.p[idx], first.n[idx], d[idx]
    seg = np.ones(len(p), int)
    mk = np.full(len(p), np.inf)
    inside = np.zeros(len(p), bool)
    alive = np.ones(len(p), bool)
    ek = None
    for _ in range(max_segments - 1):
        facing = np.where(inside[:, None], -n, n)  # normal on the incident side
        rel = np.where(inside, eta, 1.0 / eta)
        t, k = refract(dd, facing, rel)
        if ek is None:
            ek = k.copy()
        mk = np.where(alive, np.minimum(mk, np.abs(k)), mk)
        tir = k < 0
        new_d = np.where(tir[:, None], reflect(dd, facing), t)
        new_inside = np.where(tir, inside, ~inside)
        dd = np.where(alive[:, None], new_d, dd)
        seg = seg + alive
        inside = np.where(alive, new_inside, inside)
        # The next interface: inside, the far root of the chord; outside, the ray escapes.
        chord = -2.0 * dot(dd, p - np.asarray(c, float))
        p = np.where((alive & inside)[:, None], p + dd * chord[:, None], p)
        n = normalize(p - np.asarray(c, float))
        alive &= inside
        if not alive.any():
            break
    direction[idx] = dd
    segments[idx] = seg
    entry_k[idx] = ek
    min_k[idx] = mk
    return GlassPath(direction, segments, entry_k, min_k)


# -- an environment of known colours ---------------------------------------------------------------

OCTANT_COLOURS = np.array([  # index = 4 [x > 0] + 2 [y > 0] + [z > 0]; eight distinct colours
    [0.05, 0.05, 0.05], [0.0, 0.0, 0.9], [0.0, 0.8, 0.0], [0.0, 0.7, 0.7],
    [0.9, 0.0, 0.0], [0.8, 0.0, 0.8], [0.9, 0.8, 0.0], [0.95, 0.95, 0.95],
])


def octant_colour(d: np.ndarray) -> np.ndarray:
    i = 4 * (d[..., 0] > 0) + 2 * (d[..., 1] > 0) + (d[..., 2] > 0)
    return OCTANT_COLOURS[i]


def latlong_uv(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mitsuba's ``envmap`` parametrisation: u = atan2(x, -z) / 2pi (mod 1), v = acos(y) / pi."""
    d = normalize(d)
    u = np.mod(np.arctan2(d[..., 0], -d[..., 2]) / (2.0 * math.pi), 1.0)
    v = np.arccos(np.clip(d[..., 1], -1.0, 1.0)) / math.pi
    return u, v


def latlong_direction(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Inverse of :func:`latlong_uv`."""
    phi, theta = 2.0 * math.pi * u, math.pi * v
    s = np.sin(theta)
    return np.stack([s * np.sin(phi), np.cos(theta), -s * np.cos(phi)], axis=-1)


def octant_envmap(width: int = 64, height: int = 32) -> np.ndarray:
    """A lat-long bitmap whose texels carry the octant colour of their centre direction.

    With ``width`` a multiple of 4 and ``height`` even, texel edges fall on the octant planes
    (x = 0 at u = 0, 1/2; z = 0 at u = 1/4, 3/4; y = 0 at v = 1/2), so only directions within a
    texel of those planes see a bilinear blend of two colours.
    """
    u = (np.arange(width) + 0.5) / width
    v = (np.arange(height) + 0.5) / height
    uu, vv = np.meshgrid(u, v)
    return octant_colour(latlong_direction(uu, vv)).astype(np.float32)


def envmap_margin(d: np.ndarray, width: int, height: int, texels: float = 1.5) -> np.ndarray:
    """True where direction ``d`` is within ``texels`` texels of an octant boundary or a pole."""
    u, v = latlong_uv(d)
    du = np.min(np.abs(u[..., None] - np.array([0.0, 0.25, 0.5, 0.75, 1.0])), axis=-1) * width
    dv = np.min(np.abs(v[..., None] - np.array([0.0, 0.5, 1.0])), axis=-1) * height
    return (du < texels) | (dv < texels + 1.0)


# -- shading ---------------------------------------------------------------------------------------


def lambert(rho, E, n: np.ndarray, l: np.ndarray) -> np.ndarray:
    """Radiance of a Lambertian surface: rho / pi * E * max(0, n.l) (E: RGB irradiance, or I / r^2)."""
    cos = np.maximum(dot(n, l), 0.0)
    return np.asarray(rho, float) / math.pi * np.asarray(E, float) * cos[..., None]


def seed_shading(c_r, c_a, c_l, c_p, p: float, n, l, d, lit) -> np.ndarray:
    """The seed's model c = c_r c_a + S (c_r c_l max(0, n.l) + c_l c_p max(0, h.n)^p), h = normalize(l - d)."""
    c_r, c_a, c_l, c_p = (np.asarray(x, float) for x in (c_r, c_a, c_l, c_p))
    h = normalize(l - d)
    diffuse = np.maximum(dot(n, l), 0.0)[..., None] * c_r * c_l
    highlight = np.maximum(dot(h, n), 0.0)[..., None] ** p * c_l * c_p
    return c_r * c_a + np.asarray(lit, float)[..., None] * (diffuse + highlight)


# -- pixel coverage of a disk (orthographic silhouette), exactly -----------------------------------


def _disk_strip(x0: float, x1: float, y0: float, y1: float, r: float) -> float:
    """Area of the disk x^2 + y^2 <= r^2 inside [x0, x1] x [y0, y1], by exact piecewise integration.

    Over x the covered height is clamp(s(x), y0, y1) - clamp(-s(x), y0, y1) with s = sqrt(r^2 - x^2);
    between the breakpoints (where s = |y0|, |y1|, or x = +-r) each clamp is either a constant or
    +-s, and the integral of s has the antiderivative (x s + r^2 asin(x / r)) / 2.
    """
    x0, x1 = max(x0, -r), min(x1, r)
    if x1 <= x0:
        return 0.0
    cuts = {x0, x1}
    for y in (y0, y1):
        if abs(y) < r:
            xb = math.sqrt(r * r - y * y)
            cuts.update(x for x in (-xb, xb) if x0 < x < x1)
    xs = sorted(cuts)

    def S(x):  # antiderivative of s
        return 0.5 * (x * math.sqrt(max(r * r - x * x, 0.0)) + r * r * math.asin(max(-1.0, min(1.0, x / r))))

    def clamp_integral(a, b, sign, xm):
        # integral over [a, b] of clamp(sign * s(x), y0, y1), the regime read at the midpoint xm
        s = sign * math.sqrt(max(r * r - xm * xm, 0.0))
        if s <= y0:
            return y0 * (b - a)
        if s >= y1:
            return y1 * (b - a)
        return sign * (S(b) - S(a))

    area = 0.0
    for a, b in itertools.pairwise(xs):
        xm = 0.5 * (a + b)
        area += clamp_integral(a, b, +1, xm) - clamp_integral(a, b, -1, xm)
    return area


def disk_pixel_coverage(width: int, height: int, centre_px, radius_px: float) -> np.ndarray:
    """Exact fraction of each pixel covered by a disk (centre and radius in pixel units)."""
    cx, cy = centre_px
    cov = np.zeros((height, width))
    for i in range(height):
        for j in range(width):
            x0, x1, y0, y1 = j - cx, j + 1 - cx, i - cy, i + 1 - cy
            near = math.hypot(max(x0, 0, -x1), max(y0, 0, -y1))
            far = math.hypot(max(abs(x0), abs(x1)), max(abs(y0), abs(y1)))
            if near >= radius_px:
                continue
            cov[i, j] = 1.0 if far <= radius_px else _disk_strip(x0, x1, y0, y1, radius_px)
    return cov
