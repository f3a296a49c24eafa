"""Measurements that need a fresh process: ``python -m whitted_plugin.bench.worker KIND ...``.

* ``first-render``: import, load the classic scene, then time one render per ``--seeds`` entry,
  with the kernel history of each (the caller points ``DRJIT_CACHE_DIR`` at an empty folder for a cold start);
* ``memory``: one render of the classic scene; the process's own peak resident set
  (``VmHWM``) and the resident set after each pass;
* ``gradient-memory``: the classic scene at max_depth 8 rendered once forward or once backward
  (``--mode``); the peak resident set (:mod:`.gradients`).

The result is one JSON object on the last line of stdout. :func:`run_worker` starts it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

_T0 = time.perf_counter()


def _rss_mib() -> float:
    """Current resident set of this process in MiB (Linux ``/proc/self/statm``)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _status_mib(field: str) -> float:
    """A memory field of /proc/self/status (VmHWM: this process's peak resident set) in MiB."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024
    raise OSError(f"/proc/self/status has no {field}")


def first_render(args: argparse.Namespace) -> dict:
    """Time the first renders of a freshly loaded classic scene, one per seed in ``args.seeds``."""
    import whitted_plugin

    whitted_plugin.set_variant(args.variant)
    from .common import classic_scene, kernel_log, render

    imported = time.perf_counter()
    scene = classic_scene((args.resolution, args.resolution), max_depth=args.max_depth)
    loaded = time.perf_counter()
    renders = []
    for seed in (int(s) for s in args.seeds.split(",")):
        with kernel_log() as ks:
            t0 = time.perf_counter()
            render(scene, args.spp, seed=seed)
            seconds = time.perf_counter() - t0
        renders.append({"seed": seed, "seconds": seconds, **ks.to_dict()})
    return {"import_s": imported - _T0, "load_s": loaded - imported, "renders": renders,
            "rays": scene.integrator().stats.rays, "cache_dir": os.environ.get("DRJIT_CACHE_DIR")}


def memory(args: argparse.Namespace) -> dict:
    """Render the classic scene once at ``args.width`` x ``args.height`` and ``args.spp``."""
    import drjit as dr

    import whitted_plugin

    whitted_plugin.set_variant(args.variant)
    from .common import classic_scene

    scene = classic_scene((args.width, args.height))
    integrator = scene.integrator()
    before = _status_mib("VmHWM")
    trace: list[float] = []

    def progress(fraction: float) -> bool:
        trace.append(_rss_mib())
        return False

    t0 = time.perf_counter()
    image = integrator.render(scene, scene.sensors()[0], seed=0, spp=args.spp, progress=progress)
    dr.eval(image)
    dr.sync_thread()
    seconds = time.perf_counter() - t0
    stats = integrator.stats
    # VmHWM, not ru_maxrss: Linux keeps ru_maxrss across fork and exec, so a child started by a large
    # parent (the bench, pytest) would report the parent's size as its own peak.
    peak = _status_mib("VmHWM")
    return {"width": args.width, "height": args.height, "spp": args.spp, "seconds": seconds,
            "passes": stats.passes, "rays": stats.rays, "memory_budget_mb": integrator.config.memory_budget,
            "peak_rss_mib": peak, "rss_before_render_mib": before,
            "rss_after_first_pass_mib": trace[0] if trace else None,
            "rss_trace_mib": trace[:: max(1, len(trace) // 64)]}


def gradient_memory(args: argparse.Namespace) -> dict:
    """The classic scene at max_depth 8, rendered once forward or once backward (``args.mode``), with
    every BSDF parameter differentiated; the process's peak resident set."""
    import drjit as dr
    import mitsuba as mi

    import whitted_plugin

    whitted_plugin.set_variant(args.variant)
    from ..integrators.adjoint import attached
    from .common import CLASSIC_KEYS, classic_scene, differentiated

    scene = classic_scene((args.width, args.height), max_depth=8)
    params = differentiated(scene, CLASSIC_KEYS)
    integrator, sensor = scene.integrator(), scene.sensors()[0]
    before = _status_mib("VmHWM")
    t0 = time.perf_counter()
    if args.mode == "forward":
        dr.eval(integrator.render(scene, sensor, seed=0, spp=args.spp))
    else:
        grad_in = dr.full(mi.TensorXf, 1.0, (args.height, args.width, 3))
        integrator.render_backward(scene, params, grad_in, sensor, seed=0, spp=args.spp)
        dr.eval([dr.grad(v) for v in attached(params).values()])
    dr.sync_thread()
    return {"mode": args.mode, "width": args.width, "height": args.height, "spp": args.spp,
            "seconds": time.perf_counter() - t0, "peak_rss_mib": _status_mib("VmHWM"),
            "rss_before_render_mib": before, "replay_rays": integrator.replay.peak_lanes}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m whitted_plugin.bench.worker")
    parser.add_argument("kind", choices=("first-render", "memory", "gradient-memory"))
    parser.add_argument("--mode", choices=("forward", "backward"), default="forward")
    parser.add_argument("--variant", default=None)
    parser.add_argument("--resolution", type=int, default=512)
    parser.add_argument("--width", type=int, default=3840)
    parser.add_argument("--height", type=int, default=2160)
    parser.add_argument("--spp", type=int, default=4)
    parser.add_argument("--max-depth", type=int, default=8)
    parser.add_argument("--seeds", default="0,0", help="one render per seed, in this order")
    args = parser.parse_args(argv)
    kinds = {"first-render": first_render, "memory": memory, "gradient-memory": gradient_memory}
    result = kinds[args.kind](args)
    print(json.dumps(result))
    return 0


def run_worker(kind: str, options: dict, env: dict | None = None, timeout: float = 900) -> dict:
    """Run the worker in a fresh Python process and return its JSON (``env`` adds variables)."""
    cmd = [sys.executable, "-m", "whitted_plugin.bench.worker", kind]
    for name, value in options.items():
        if value is not None:
            cmd += [f"--{name.replace('_', '-')}", str(value)]
    full_env = dict(os.environ, **(env or {}))
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=full_env, timeout=timeout)
    if r.returncode != 0:
        tail = (r.stderr or r.stdout).strip().splitlines()[-5:]
        raise RuntimeError(f"bench worker {kind} failed (exit {r.returncode}): " + " | ".join(tail))
    result = json.loads(r.stdout.strip().splitlines()[-1])
    result["process_s"] = time.perf_counter() - t0
    return result


if __name__ == "__main__":
    sys.exit(main())
