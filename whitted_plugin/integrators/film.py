"""The integrator's side of the film: which channels an image has, what each sample writes to them,
the depth convention and the per-pixel ray count.

Channels are R, G, B, then A when the Mitsuba film has alpha, then the AOVs asked for, in the order
asked (:data:`AOV_CHANNELS`). Mitsuba's image block holds the same values with a weight channel
after A. ``depth`` is the distance from the camera's position to the first hit along the eye ray
(0 on a miss): Mitsuba's camera rays start on the near clip plane, so the distance from there to
the camera is added. ``rays`` counts every ray cast for the pixel, shadow rays and all samples
included; it is summed as integers beside the block and written into its channel at the end.
"""

from __future__ import annotations

import re

import drjit as dr
import mitsuba as mi

AOV_CHANNELS: dict[str, tuple[str, ...]] = {
    "depth": ("depth.Z",),
    "normal": ("normal.X", "normal.Y", "normal.Z"),
    "albedo": ("albedo.R", "albedo.G", "albedo.B"),
    "rays": ("rays.count",),
    "position": ("position.X", "position.Y", "position.Z"),
    "uv": ("uv.U", "uv.V", "uv.A"),
    "emission": ("emission.R", "emission.G", "emission.B"),
    "shape_index": ("shape_index.ID",),
}


def aov_channel_names(aovs) -> list[str]:
    """The channel names of the AOVs ``aovs`` (names of :data:`AOV_CHANNELS`), in order."""
    return [c for name in aovs for c in AOV_CHANNELS[name]]


def aov_values(aovs, result) -> list:
    """Each AOV channel's value per sample of a :class:`~.wavefront.TraceResult`."""
    out = []
    for name in aovs:
        if name == "depth":
            out.append(result.depth)
        elif name in ("normal", "albedo", "position", "emission", "uv"):
            v = getattr(result, name)
            out += [v.x, v.y, v.z]
        elif name == "shape_index":
            out.append(result.shape_index)
        elif name == "rays":
            out.append(mi.Float(result.rays))  # replaced by the exact per-pixel count when developed
    return out


def channel_names(film: mi.Film, aovs) -> list[str]:
    """The developed image's channels: R, G, B, A (if the film has alpha), then the AOVs."""
    alpha = mi.has_flag(film.flags(), mi.FilmFlags.Alpha)
    return ["R", "G", "B", *(["A"] if alpha else []), *aov_channel_names(aovs)]


class Film:
    """One frame's film: Mitsuba's film and image block, the ray counts, and the channel layout."""

    def __init__(self, sensor: mi.Sensor, aovs):
        self.mi_film = sensor.film()
        self.aovs = tuple(aovs)
        self.size = tuple(int(v) for v in self.mi_film.crop_size())
        self.offset = tuple(int(v) for v in self.mi_film.crop_offset())
        self.alpha = mi.has_flag(self.mi_film.flags(), mi.FilmFlags.Alpha)
        self.box = self.mi_film.rfilter().radius() <= 0.5  # each sample reaches its own pixel only
        self.eye = mi.Point3f(sensor.world_transform().translation())
        self.mi_film.prepare(aov_channel_names(self.aovs))
        self.block = self.mi_film.create_block()
        w, h = self.size
        self.counts = dr.zeros(mi.UInt32, w * h)
        # The developed image, written beside the block where rows are stored directly (see put_rows).
        self.image = dr.zeros(mi.Float, w * h * (self.block.channel_count() - 1)) if self._develops_here() else None

    def channel_names(self) -> list[str]:
        return channel_names(self.mi_film, self.aovs)

    def _develops_here(self) -> bool:
        """Whether the frame develops its own image as :meth:`put_rows` stores the rows: a JIT variant,
        rows stored straight into the block (a box filter, no border), and Mitsuba's ``hdrfilm`` in RGB(A),
        whose ``develop`` is then a channel shuffle and a division by the weight. Done in the kernel that
        stores the rows, that avoids ``develop``'s gathers: on this AVX-512 machine a gather followed by
        Dr.Jit's non-temporal output stores runs about 6x slower than with plain stores, and that one
        kernel took 7-18 ms of a 512x512 frame."""
        if not dr.is_jit_v(mi.Float) or not self.box or self.block.border_size() != 0:
            return False
        if self.mi_film.class_name() != "HDRFilm":
            return False
        return re.search(r"pixel_format = rgba?,", str(self.mi_film)) is not None

    def depth_from_eye(self, result, rays: mi.Ray3f) -> None:
        """Turn the first hit's distance along the ray into the distance from the camera's position."""
        if result.depth is None:
            return
        near = dr.dot(rays.o - self.eye, rays.d)
        result.depth = dr.select(result.depth > 0, result.depth + near, 0.0)

    def sample_values(self, L: mi.Color3f | None, result) -> list:
        """The block channels of each sample: colour (unless ``L`` is None), alpha, weight, AOVs."""
        weight = dr.full(mi.Float, 1.0, dr.width(result.valid))
        colour = [] if L is None else [L.x, L.y, L.z]
        coverage = dr.select(result.valid, 1.0, 0.0) if result.alpha is None else result.alpha
        alpha = [coverage] if self.alpha else []
        return colour + alpha + [weight] + aov_values(self.aovs, result)

    def put_rows(self, y0: int, y1: int, values: list) -> None:
        """Write one value per pixel for rows ``[y0, y1)`` of the crop window (row-major); each row is
        written once per frame. With a box filter (which reaches no neighbour) and a block without a
        border, the values are stored straight into the block's tensor: the same image as its
        filtered, atomic ``put``, in about two thirds of the time at 512x512."""
        w = self.size[0]
        pixel = dr.arange(mi.UInt32, w * (y1 - y0)) + dr.opaque(mi.UInt32, y0 * w)
        if self.box and self.block.border_size() == 0:
            tensor = self.block.tensor()
            channels = tensor.shape[2]
            for k, value in enumerate(values):
                dr.scatter(tensor.array, value, pixel * channels + k)
            if self.image is not None:
                # What hdrfilm's develop computes from the block (the channels but the weight, each divided
                # by the weight unless it is 0), here, where the values are at hand.
                w_k = 4 if self.alpha else 3
                weight = values[w_k]
                weight = dr.select(weight == 0.0, 1.0, weight)
                for k, value in enumerate(values[:w_k] + values[w_k + 1:]):
                    dr.scatter(self.image, value / weight, pixel * (channels - 1) + k)
            return
        w_o = dr.opaque(mi.UInt32, w)
        pos = mi.Point2f(mi.Float(pixel % w_o), mi.Float(pixel // w_o)) + mi.Point2f(self.offset)
        self.block.put(pos, values)

    def splat(self, pos: mi.Point2f, values: list) -> None:
        """Splat samples at continuous film positions with the film's reconstruction filter."""
        self.image = None  # (Mitsuba's develop, then)
        self.block.put(pos, values)

    def add_rays(self, rays: mi.UInt32, pixel: mi.UInt32, active: mi.Bool) -> None:
        dr.scatter_add(self.counts, rays, pixel, active)

    def put_rays(self, rays: mi.UInt32, pixel: mi.UInt32) -> None:
        """Store the ray counts of pixels ``pixel`` (each pixel at most once per frame)."""
        dr.scatter(self.counts, rays, pixel)

    def set_rays(self, rays: mi.UInt32) -> None:
        self.counts = mi.UInt32(rays)

    def evaluate(self) -> None:
        dr.eval(self.block.tensor(), self.counts, self.image)

    def total_rays(self) -> int:
        return int(dr.sum(mi.UInt64(self.counts)).numpy().item())

    def develop(self, develop: bool = True) -> mi.TensorXf:
        """The image (or, with ``develop=False``, the raw block) of everything written."""
        self.mi_film.put_block(self.block)  # (the film's own storage, for its bitmap() and write())
        if not develop:
            return self.block.tensor()
        if self.image is not None:
            w, h = self.size
            image = mi.TensorXf(self.image, (h, w, self.block.channel_count() - 1))
        else:
            image = self.mi_film.develop()
        if "rays" in self.aovs:
            names = self.channel_names()
            image = _with_channel(image, mi.Float(self.counts), names.index("rays.count") - len(names))
        return image


def _with_channel(image: mi.TensorXf, values: mi.Float, channel: int) -> mi.TensorXf:
    """``image`` with channel ``channel`` (negative: from the end) replaced by ``values``."""
    h, w, c = image.shape
    data = image.array
    dr.scatter(data, values, dr.arange(mi.UInt32, w * h) * c + (c + channel))
    return mi.TensorXf(data, image.shape)
