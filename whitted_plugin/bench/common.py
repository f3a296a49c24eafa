"""Shared pieces of the benchmark: timing, kernel accounting, errors, scenes and machine facts.

Dr.Jit's LLVM backend launches kernels asynchronously: every timed region here ends with
``dr.sync_thread()``, or it would measure only the launch.
"""

from __future__ import annotations

import contextlib
import math
import os
import platform
import statistics
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CLASSIC_XML = ROOT / "usd_scenes" / "whitted_1980.xml"


def sync() -> None:
    """Wait until every kernel launched so far has finished."""
    dr.sync_thread()


@dataclass
class Timing:
    """Wall-clock seconds of repeated runs of the same work."""

    seconds: list[float]

    @property
    def median(self) -> float:
        return statistics.median(self.seconds)

    @property
    def best(self) -> float:
        return min(self.seconds)

    def to_dict(self) -> dict:
        return {"median_s": self.median, "min_s": self.best, "runs_s": list(self.seconds)}


def time_runs(fn: Callable[[int], object], repeats: int, warmup: int = 1) -> tuple[Timing, object]:
    """Call ``fn(k)`` ``warmup`` times untimed, then ``repeats`` times timed; returns the timing and
    the last result. ``fn`` must finish its own work (evaluate and sync) before returning."""
    for k in range(warmup):
        fn(k)
    times, result = [], None
    for k in range(repeats):
        t0 = time.perf_counter()
        result = fn(warmup + k)
        times.append(time.perf_counter() - t0)
    return Timing(times), result


@dataclass
class KernelStats:
    """What Dr.Jit's kernel history recorded over a region (times in milliseconds)."""

    launched: int = 0
    compiled: int = 0  # JIT kernels that missed the kernel cache (in memory and on disk)
    codegen_ms: float = 0.0  # tracing to LLVM IR: paid on every launch, cache hit or not
    backend_ms: float = 0.0  # LLVM compilation: paid on cache misses only
    execution_ms: float = 0.0
    top: list = field(default_factory=list)  # the costliest kernels, aggregated by hash

    @property
    def compile_ms(self) -> float:
        return self.codegen_ms + self.backend_ms

    def to_dict(self) -> dict:
        d = asdict(self)
        d["compile_ms"] = self.compile_ms
        return d


def summarize_history(history: list[dict], top: int = 5) -> KernelStats:
    """Totals of a ``dr.kernel_history()`` list, and its ``top`` kernels by execution time."""
    stats = KernelStats(launched=len(history))
    by_hash: dict[str, dict] = {}
    for e in history:
        stats.codegen_ms += float(e.get("codegen_time", 0.0))
        stats.backend_ms += float(e.get("backend_time", 0.0))
        stats.execution_ms += float(e.get("execution_time", 0.0))
        if "cache_hit" in e and not e["cache_hit"]:
            stats.compiled += 1
        key = str(e.get("hash", e.get("type")))
        agg = by_hash.setdefault(key, {"kernel": key, "launches": 0, "execution_ms": 0.0, "lanes": 0,
                                       "operations": int(e.get("operation_count", 0))})
        agg["launches"] += 1
        agg["execution_ms"] += float(e.get("execution_time", 0.0))
        agg["lanes"] += int(e.get("size", 0))
    stats.top = sorted(by_hash.values(), key=lambda a: -a["execution_ms"])[:top]
    return stats


@contextlib.contextmanager
def kernel_log(top: int = 5) -> Iterator[KernelStats]:
    """Record the kernels launched inside the ``with`` block into the yielded :class:`KernelStats`."""
    previous = dr.flag(dr.JitFlag.KernelHistory)
    sync()
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history()  # drop what came before
    stats = KernelStats()
    try:
        yield stats
    finally:
        sync()
        filled = summarize_history(dr.kernel_history(), top)
        dr.set_flag(dr.JitFlag.KernelHistory, previous)
        for name, value in asdict(filled).items():
            setattr(stats, name, value)


def classic_scene(resolution: tuple[int, int], **integrator) -> mi.Scene:
    """The classic scene (``usd_scenes/whitted_1980.xml``, the same picture as the USD file) at
    ``resolution``, with ``integrator`` overriding the ``whitted`` parameters."""
    from ..scene_io import LoadOptions, load_scene

    if not CLASSIC_XML.exists():
        raise FileNotFoundError(f"the classic scene '{CLASSIC_XML}' is missing (the bench runs from a checkout)")
    return load_scene(CLASSIC_XML, LoadOptions(resolution=resolution, integrator=dict(integrator)))


def render(scene: mi.Scene, spp: int, seed: int = 0) -> mi.TensorXf:
    """Render the scene's first sensor with its integrator and wait for the result."""
    image = scene.integrator().render(scene, scene.sensors()[0], seed=seed, spp=spp)
    dr.eval(image)
    sync()
    return image


def rgb(image: mi.TensorXf) -> np.ndarray:
    """The colour channels of a rendered image as an (H, W, 3) float64 array."""
    return np.array(image, dtype=np.float64)[..., :3]


def rmse(image: np.ndarray, reference: np.ndarray) -> float:
    """Root-mean-square error over every pixel and colour channel (linear values)."""
    return float(np.sqrt(np.mean((np.asarray(image)[..., :3] - reference[..., :3]) ** 2)))


def loglog_slope(x: list[float], y: list[float]) -> float:
    """Least-squares slope of log y against log x (y ~ x^slope)."""
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    return float(np.polyfit(lx, ly, 1)[0]) if len(lx) >= 2 else math.nan


def machine() -> dict:
    """The CPU model, core counts, memory and operating system of this machine."""
    model = platform.processor() or platform.machine()
    with contextlib.suppress(OSError), open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    ram = None
    with contextlib.suppress(OSError, ValueError), open("/proc/meminfo") as f:
        for line in f:
            if line.startswith("MemTotal:"):
                ram = int(line.split()[1]) * 1024
                break
    return {"cpu": model, "cores": os.cpu_count(), "drjit_threads": dr.thread_count(),
            "ram_bytes": ram, "ram_gib": ram / 2**30 if ram else None,
            "os": platform.platform(), "machine": platform.machine()}


def versions() -> dict:
    """Versions of everything the numbers depend on."""
    from .. import __version__, backend

    report = backend.probe()
    return {"whitted_plugin": __version__, "mitsuba": mi.__version__, "drjit": dr.__version__,
            "python": platform.python_version(), "numpy": np.__version__,
            "llvm": report.llvm_version, "llvm_path": report.llvm_path}


def differentiated(scene: mi.Scene, suffixes: tuple[str, ...]) -> mi.SceneParameters:
    """``mi.traverse(scene)`` with derivatives enabled on the keys that end with one of ``suffixes``."""
    params = mi.traverse(scene)
    for key, value in params.items():
        if key.endswith(suffixes) and dr.is_diff_v(value):
            dr.enable_grad(value)
    params.update()
    return params


# The classic scene's BSDF parameters that the derivatives item differentiates.
CLASSIC_KEYS = (".diffuse_reflectance", ".reflectivity", ".transmittance", ".eta", "color0.value", "color1.value")
