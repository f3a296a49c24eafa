"""Derivatives: the backward pass against the forward render, against ``prb``, and its peak memory.

* time: ``render_backward`` (the adjoint replay, :mod:`whitted_plugin.integrators.adjoint`) against
  the primal ``render`` on the same scene and seed (target: at most 3x), on the classic scene
  (max_depth 8, every BSDF parameter differentiated) and on Mitsuba's diffuse Cornell box (the
  red wall's reflectance), where ``prb`` (max_depth 2: direct lighting, as Whitted's) does the same
  backward pass;
* memory: the peak resident set of a fresh process that renders the classic scene at max_depth 8
  once forward and, in another process, once backward (:mod:`.worker`, kind ``gradient-memory``).
"""

from __future__ import annotations

import drjit as dr
import mitsuba as mi

from ..integrators.adjoint import attached
from .common import CLASSIC_KEYS, classic_scene, differentiated, sync, time_runs
from .worker import run_worker

TARGET_RATIO = 3.0
FULL = (512, 512, 1)  # the 512 x 512, max_depth 8


def _times(scene: mi.Scene, params, spp: int, repeats: int) -> dict:
    """Median forward (primal render) and backward (render_backward of an all-ones adjoint) seconds."""
    integrator = scene.integrator()
    sensor = scene.sensors()[0]

    def forward(k):
        image = integrator.render(scene, sensor, seed=0, spp=spp)
        dr.eval(image)
        sync()
        return image

    image = forward(0)
    grad_in = dr.full(mi.TensorXf, 1.0, image.shape)

    def backward(k):
        integrator.render_backward(scene, params, grad_in, sensor, seed=0, spp=spp)
        dr.eval([dr.grad(v) for v in attached(params).values()])
        sync()
        for v in attached(params).values():
            dr.clear_grad(v)

    t_f, _ = time_runs(forward, repeats)
    # Two untimed backward passes, as the forward's (the call above and time_runs' own): the first
    # records the replayed steps, the second records again those whose literal inputs changed
    # (Dr.Jit's auto-opaque); from the third on every step is a replay.
    t_b, _ = time_runs(backward, repeats, warmup=2)
    return {"forward_s": t_f.median, "backward_s": t_b.median, "ratio": t_b.median / t_f.median}


def measure(res: int, spp: int, repeats: int, memory_size: tuple[int, int, int] = FULL) -> dict:
    """Backward/forward times on the classic scene and the Cornell box (with prb's), and peak memory."""
    classic = classic_scene((res, res), max_depth=8)
    out = {"res": res, "spp": spp, "target_ratio": TARGET_RATIO,
           "classic": _times(classic, differentiated(classic, CLASSIC_KEYS), spp, repeats)}
    box = mi.cornell_box()
    box["sensor"]["film"].update(width=res, height=res)
    box_out = {}
    for name in ("whitted", "prb"):
        box["integrator"] = {"type": name, "max_depth": 2}
        scene = mi.load_dict(box)
        box_out[name] = _times(scene, differentiated(scene, ("red.reflectance.value",)), spp, repeats)
    box_out["whitted_backward_over_prb_backward"] = box_out["whitted"]["backward_s"] / box_out["prb"]["backward_s"]
    out["cornell_box"] = box_out
    w, h, s = memory_size
    mem = {mode: run_worker("gradient-memory", {"width": w, "height": h, "spp": s, "mode": mode,
                                                "variant": mi.variant()})
           for mode in ("forward", "backward")}
    mem["backward_over_forward"] = mem["backward"]["peak_rss_mib"] / mem["forward"]["peak_rss_mib"]
    out["memory"] = mem
    out["meets_target"] = out["classic"]["ratio"] <= TARGET_RATIO
    return out
