"""Inverse rendering with the ``whitted`` integrator: recover a glass sphere's index of refraction and
colour and a point light's intensity from a target image, with Mitsuba's Adam optimizer.

    PYTHONPATH=. .venv/bin/python examples/optimize_glass.py [--res 32] [--iterations 60]

The target is rendered with the true values; the optimisation starts from wrong ones and follows
``mi.render(scene, params)``'s derivatives (the adjoint replay of the ray tree, through the
refracted directions for the index). Printed: the loss and the values every few steps, and at the
end each value's error against the truth.
"""

from __future__ import annotations

import argparse

import drjit as dr
import mitsuba as mi

import whitted_plugin  # noqa: F401  (registers the plugins, picks a variant)

TRUTH = {"glass.bsdf.eta": 1.5, "glass.bsdf.transmittance": [0.9, 0.6, 0.3], "light.intensity.value": [8.0] * 3}
START = {"glass.bsdf.eta": 1.3, "glass.bsdf.transmittance": [0.5, 0.5, 0.5], "light.intensity.value": [5.0] * 3}


def scene(res: int) -> mi.Scene:
    """A glass sphere in front of a diffuse wall lit by a point light between them (no shadow edge moves)."""
    T = mi.ScalarTransform4f
    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "whitted", "max_depth": 4},  # eye, into the glass, out, the wall
        "sensor": {"type": "perspective", "fov": 40, "to_world": T().look_at([0, 0.5, -4], [0, 0, 0], [0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": res, "height": res * 3 // 4, "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": 1}},
        "wall": {"type": "rectangle", "to_world": T().translate([0, 0, 2.5]).rotate([0, 1, 0], 180).scale(4),
                 "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": [0.7, 0.7, 0.7]}},
        "glass": {"type": "sphere", "center": [0, 0, 0], "radius": 0.8,
                  "bsdf": {"type": "whitted_bsdf", "diffuse_reflectance": 0.0, "specular_reflectance": 0.0,
                           "reflectivity": 1.0, "transmittance": [0.9, 0.6, 0.3], "eta": 1.5, "fresnel": True}},
        "light": {"type": "point", "position": [0.4, 1.2, 1.6], "intensity": {"type": "rgb", "value": [8.0] * 3}},
    })


def _value(v) -> list[float]:
    return [float(x) for x in dr.ravel(v).numpy()]


# Adam's steps are about its learning rate in size: each value gets one in proportion to its scale,
# decayed by DECAY a step so that the values settle instead of circling the optimum.
RATES = {"glass.bsdf.eta": 0.015, "glass.bsdf.transmittance": 0.06, "light.intensity.value": 0.3}
DECAY = 0.95
BETA_1 = 0.8  # less momentum than Adam's default 0.9: the values overshoot less


def optimize(res: int = 32, iterations: int = 60, log=print) -> dict:
    """Run the optimisation; returns the losses, the recovered values and their relative errors."""
    sc = scene(res)
    params = mi.traverse(sc)
    target = mi.render(sc, seed=0)
    for key, value in START.items():
        params[key] = mi.Float(value) if isinstance(value, float) else mi.Color3f(*value)
    params.update()
    opt = mi.ad.Adam(lr=0.01, beta_1=BETA_1)
    for key in START:
        opt[key] = params[key]
    opt.set_learning_rate(RATES)
    params.update(opt)
    losses = []
    for it in range(iterations):
        image = mi.render(sc, params, seed=0, seed_grad=1)
        loss = dr.mean(dr.square(image - target), axis=None)
        dr.backward(loss)
        opt.step()
        opt.set_learning_rate({k: r * DECAY ** (it + 1) for k, r in RATES.items()})
        opt["glass.bsdf.eta"] = dr.clip(opt["glass.bsdf.eta"], 1.01, 3.0)
        opt["glass.bsdf.transmittance"] = dr.clip(opt["glass.bsdf.transmittance"], 0.0, 1.0)
        opt["light.intensity.value"] = dr.maximum(opt["light.intensity.value"], 0.0)
        params.update(opt)
        losses.append(float(loss.array[0]))
        if log is not None and (it % 10 == 0 or it + 1 == iterations):
            log(f"step {it:4d}  loss {losses[-1]:.3e}  " +
                "  ".join(f"{k.split('.')[0]}.{k.split('.')[-1 if 'value' not in k else -2]} "
                          f"{[round(x, 4) for x in _value(params[k])]}" for k in START))
    values = {k: _value(params[k]) for k in START}
    truth = {k: v if isinstance(v, list) else [v] for k, v in TRUTH.items()}
    errors = {k: max(abs(v - t) / t for v, t in zip(values[k], truth[k], strict=True)) for k in START}
    return {"losses": losses, "values": values, "relative_errors": errors}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--res", type=int, default=32, help="image width (height: 3/4 of it)")
    parser.add_argument("--iterations", type=int, default=60)
    args = parser.parse_args()
    out = optimize(args.res, args.iterations)
    print(f"loss fell by {out['losses'][0] / out['losses'][-1]:.0f}x")
    for key, err in out["relative_errors"].items():
        print(f"{key}: {out['values'][key]} (truth {TRUTH[key]}), relative error {100 * err:.2f} %")


if __name__ == "__main__":
    main()
