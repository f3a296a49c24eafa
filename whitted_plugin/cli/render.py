"""``whitted render SCENE -o OUT``: render a Mitsuba XML or USD scene to an EXR or PNG image."""

from __future__ import annotations

import argparse
import time

from ..scene_io import LoadOptions, SceneError, load_scene
from .errors import UsageError

SHADINGS = ("physical", "classic")


def parse_resolution(text: str) -> tuple[int, int]:
    """``"640x480"`` -> ``(640, 480)``."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad resolution {text!r}: expected WIDTHxHEIGHT, e.g. 640x480") from None
    if w < 1 or h < 1 or w * h > 2**28:
        raise argparse.ArgumentTypeError(
            f"bad resolution {text!r}: each side must be >= 1 and the image at most 2^28 pixels")
    return w, h


def _positive(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def _non_negative(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return v


def add_parser(sub) -> None:
    p = sub.add_parser("render", help="render a scene to an image",
                       description="Render a Mitsuba XML or USD scene with the Whitted integrator.")
    p.add_argument("scene", help="scene file (.xml, .usd, .usda, .usdc, .usdz)")
    p.add_argument("-o", "--output", required=True, help="output image: .exr (linear, with AOVs) or .png (sRGB)")
    p.add_argument("--spp", type=_positive, help="samples per pixel (default: the scene's sampler)")
    p.add_argument("--max-depth", type=_positive, help="longest chain of rays, the eye ray included")
    p.add_argument("--resolution", type=parse_resolution, metavar="WxH", help="image size, e.g. 640x480")
    p.add_argument("--variant", help="Mitsuba variant, e.g. llvm_ad_rgb or cuda_ad_rgb (default: best available)")
    p.add_argument("--shading", choices=SHADINGS, help="physical (Mitsuba units) or classic (the seed's model)")
    p.add_argument("--aov", default="", metavar="LIST", help="extra channels for EXR: depth,normal,albedo,rays")
    p.add_argument("--seed", type=_non_negative, default=0, help="random seed (default: 0)")
    p.add_argument("--camera", metavar="PRIM_PATH", help="USD camera prim to render through")
    p.add_argument("--frame", type=float, help="USD time code to render")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    # Validate everything cheap before loading Mitsuba and the scene.
    from ..imageio import check_output_path, write_image
    from ..integrators.whitted import parse_aovs
    try:
        out = check_output_path(args.output)
        aovs = parse_aovs(args.aov)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if aovs and out.suffix.lower() == ".png":
        raise UsageError(f"AOVs ({args.aov}) need an .exr output; '{out}' is a PNG")

    import drjit as dr

    import whitted_plugin

    try:
        variant = whitted_plugin.set_variant(args.variant)
    except (ValueError, AttributeError, ImportError, RuntimeError) as e:
        raise UsageError(f"cannot use variant {args.variant!r}: {e}") from None

    overrides: dict = {}
    if args.max_depth is not None:
        overrides["max_depth"] = args.max_depth
    if args.shading is not None:
        overrides["shading"] = args.shading
    if aovs:
        overrides["aovs"] = ",".join(aovs)
    options = LoadOptions(integrator=overrides, resolution=args.resolution, camera=args.camera, frame=args.frame)
    try:
        scene = load_scene(args.scene, options)
    except SceneError as e:
        raise UsageError(str(e)) from None
    for note in options.notes:
        print(f"whitted: note: {note}")

    integrator = scene.integrator()
    sensor = scene.sensors()[0]
    film = sensor.film()
    spp = args.spp or sensor.sampler().sample_count()
    width, height = film.crop_size()

    progress = None if args.quiet else _progress_bar(integrator.max_depth)
    t0 = time.perf_counter()
    image = integrator.render(scene, sensor, seed=args.seed, spp=spp, progress=progress)
    dr.eval(image)
    elapsed = time.perf_counter() - t0
    if progress is not None:
        progress.close()

    pixels = image.numpy()
    channels = _channel_names(film, integrator, pixels.shape[2])
    write_image(out, pixels, channels)
    rays = integrator.last_ray_count
    if not args.quiet:
        print(f"{args.scene}: {width}x{height}, {spp} spp, {variant}, {elapsed:.2f} s, "
              f"{rays:,} rays, {rays / elapsed / 1e6:.1f} M rays/s -> {out}")
    return 0


def _channel_names(film, integrator, count: int) -> list[str]:
    import mitsuba as mi

    base = ["R", "G", "B"] + (["A"] if mi.has_flag(film.flags(), mi.FilmFlags.Alpha) else [])
    names = base + integrator.aov_names()
    return names if len(names) == count else [f"C{i}" for i in range(count)]


def _progress_bar(max_depth: int):
    from tqdm import tqdm

    bar = tqdm(total=max_depth, desc="tracing", unit="depth", delay=0.5, leave=False)

    class Progress:
        def __call__(self, depth: int, live_rays: int) -> None:
            bar.set_postfix_str(f"{live_rays:,} live rays", refresh=False)
            bar.update(depth + 1 - bar.n)

        def close(self) -> None:
            bar.close()

    return Progress()
