"""Image metrics: relative errors, the per-pixel Z-test of Mitsuba's render tests, FLIP, and slopes.

A :class:`Metric` is one number with its tolerance, the direction of the test and the reason the
tolerance is what it is; a case passes when all of its checked metrics pass. Metrics with
``op="info"`` are shown but never fail (the difference to plain ``path``, for instance).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass
class Metric:
    name: str
    value: float
    tolerance: float | None
    op: str          # "<=", ">=", "==" (exact count), "in" (value within [tolerance[0], tolerance[1]]) or "info"
    basis: str       # what the tolerance rests on
    unit: str = ""
    upper: float | None = None  # for op "in": the interval is [tolerance, upper]

    @property
    def passed(self) -> bool:
        v = self.value
        if self.op == "info":
            return True
        if v is None or not np.isfinite(v):
            return False
        if self.op == "<=":
            return v <= self.tolerance
        if self.op == ">=":
            return v >= self.tolerance
        if self.op == "==":
            return v == self.tolerance
        if self.op == "in":
            return self.tolerance <= v <= self.upper
        raise ValueError(f"unknown metric op {self.op!r}")

    def tolerance_text(self) -> str:
        if self.op == "info":
            return "(shown)"
        if self.op == "in":
            return f"in [{_fmt(self.tolerance)}, {_fmt(self.upper)}]"
        return f"{self.op} {_fmt(self.tolerance)}"

    def to_json(self) -> dict:
        d = asdict(self)
        d["passed"] = self.passed
        return d


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, (int, np.integer)) or (isinstance(x, float) and x.is_integer() and abs(x) < 1e6):
        return str(int(x))
    return f"{x:.3g}"


def luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb[..., 0] * 0.2126 + rgb[..., 1] * 0.7152 + rgb[..., 2] * 0.0722


def mean_relative_error(test: np.ndarray, ref: np.ndarray, mask: np.ndarray | None = None) -> float:
    """sum |test - ref| / sum |ref| over the masked pixels (all channels): a mean error relative to the image."""
    if mask is not None:
        test, ref = test[mask], ref[mask]
    den = float(np.sum(np.abs(ref)))
    return float(np.sum(np.abs(test - ref))) / den if den > 0 else float(np.sum(np.abs(test - ref)))


def signed_mean_relative_error(test: np.ndarray, ref: np.ndarray) -> float:
    """(mean(test) - mean(ref)) / mean(ref): the bias of the image's mean."""
    m = float(np.mean(ref))
    return (float(np.mean(test)) - m) / m if m != 0 else float(np.mean(test))


def max_relative_error(test: np.ndarray, ref: np.ndarray, mask: np.ndarray, floor: float) -> float:
    """max |test - ref| / max(|ref|, floor) over the masked pixels."""
    if not mask.any():
        return 0.0
    err = np.abs(test - ref) / np.maximum(np.abs(ref), floor)
    return float(np.max(err[mask]))


def _erfc(x: np.ndarray) -> np.ndarray:
    return np.vectorize(math.erfc, otypes=[float])(x)


@dataclass
class ZTest:
    """Mitsuba's per-pixel Z-test, in its two-sample form.

    z = |mean_a - mean_b| / sqrt(var_a / n_a + var_b / n_b) per pixel-channel, with per-sample
    variances from the ``moment`` integrator floored at ``var_floor`` (as Mitsuba's tests do, so
    noise-free pixels do not turn float rounding into infinite z). Two-sided p-values; the image
    fails when the smallest p is below the Sidak-corrected level 1 - (1 - alpha)^(1 / N).
    """

    z: np.ndarray
    p: np.ndarray
    alpha: float
    alpha_pixel: float
    count: int

    @property
    def min_p(self) -> float:
        return float(np.min(self.p))

    @property
    def failing(self) -> int:
        return int(np.sum(self.p < self.alpha_pixel))

    @property
    def passed(self) -> bool:
        return self.min_p >= self.alpha_pixel


def z_test(mean_a, var_a, n_a: int, mean_b, var_b, n_b: int, alpha: float = 0.01,
           var_floor: float = 1e-4) -> ZTest:
    se = np.sqrt(np.maximum(var_a, var_floor) / n_a + np.maximum(var_b, var_floor) / n_b)
    z = np.abs(mean_a - mean_b) / se
    p = _erfc(z.ravel() / math.sqrt(2.0)).reshape(z.shape)
    count = int(z.size)
    alpha_pixel = 1.0 - (1.0 - alpha) ** (1.0 / count)
    return ZTest(z, p, alpha, alpha_pixel, count)


def mean_error_noise(var_a, n_a: int, var_b, n_b: int, ref_mean: float) -> float:
    """Standard error of the relative difference of two image means (pixels are independent samples)."""
    N = np.size(var_a)
    var = np.sum(np.maximum(var_a, 0) / n_a + np.maximum(var_b, 0) / n_b)
    return float(math.sqrt(var) / N / abs(ref_mean)) if ref_mean else float("inf")


def to_srgb(linear: np.ndarray) -> np.ndarray:
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def flip(test: np.ndarray, ref: np.ndarray) -> tuple[float, np.ndarray]:
    """NVIDIA FLIP (LDR, on the sRGB-encoded, clamped images): the mean and the magma error map."""
    import flip_evaluator

    t = np.ascontiguousarray(to_srgb(_rgb(test)), dtype=np.float32)
    r = np.ascontiguousarray(to_srgb(_rgb(ref)), dtype=np.float32)
    emap, mean, _ = flip_evaluator.evaluate(r, t, "LDR")
    return float(mean), np.asarray(emap, dtype=np.float32)


def _rgb(img: np.ndarray) -> np.ndarray:
    if img.ndim == 2:
        img = img[..., None]
    if img.shape[2] == 1:
        img = np.repeat(img, 3, axis=2)
    return img[..., :3]


def loglog_slope(x, y) -> tuple[float, float]:
    """Least-squares slope of log y against log x, and its standard error."""
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    A = np.stack([lx, np.ones_like(lx)], axis=1)
    coef, _res, _, _ = np.linalg.lstsq(A, ly, rcond=None)
    n = len(lx)
    if n > 2:
        resid = ly - A @ coef
        s2 = float(resid @ resid) / (n - 2)
        se = math.sqrt(s2 / float(np.sum((lx - lx.mean()) ** 2)))
    else:
        se = float("nan")
    return float(coef[0]), se
