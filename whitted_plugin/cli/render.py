"""``whitted render SCENE -o OUT``: render a Mitsuba XML or USD scene to an EXR or PNG image."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import time

from .. import settings
from ..errors import RenderCancelled
from ..scene_io import LoadOptions, SceneError, load_scene
from .errors import UsageError, use_variant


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


def _int_at_least(minimum: int):
    """An argparse type: an integer >= ``minimum``."""
    what = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    return parse


_positive, _non_negative = _int_at_least(1), _int_at_least(0)


def add_parser(sub) -> None:
    p = sub.add_parser("render", help="render a scene to an image",
                       description="Render a Mitsuba XML or USD scene with the Whitted integrator.")
    p.add_argument("scene", help="scene file (.xml, .usd, .usda, .usdc, .usdz)")
    p.add_argument("-o", "--output", required=True, help="output image: .exr (linear, with AOVs) or .png (sRGB)")
    p.add_argument("--spp", type=_positive, help="samples per pixel (default: the scene's sampler)")
    p.add_argument("--resolution", type=parse_resolution, metavar="WxH", help="image size, e.g. 640x480")
    p.add_argument("--variant", help="Mitsuba variant, e.g. llvm_ad_rgb or cuda_ad_rgb (default: best available)")
    p.add_argument("--seed", type=_non_negative, default=0, help="random seed (default: 0)")
    settings.add_arguments(p.add_argument_group("integrator settings (default: the scene's, else as shown)"))
    p.add_argument("--camera", metavar="PRIM_PATH", help="USD camera prim to render through")
    p.add_argument("--frame", type=float, help="USD time code to render")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no summary")
    farm = p.add_argument_group("many frames and many machines (Dask; see docs/distributed.md)")
    farm.add_argument("--frames", metavar="RANGE",
                      help="USD time codes to render, one task each: 1-240, 1-240:2, 1,5,9 (the output name "
                           "takes the frame number where it has '#': frame_####.exr)")
    farm.add_argument("--tiles", type=_positive, metavar="N",
                      help="split each frame into N bands of rows rendered as separate tasks and assembled "
                           "(grid, jitter, adaptive: the same image bit for bit)")
    farm.add_argument("--scheduler", metavar="ADDRESS",
                      help="send the tasks to a running Dask scheduler, e.g. tcp://10.0.0.1:8786")
    farm.add_argument("--workers", type=_positive, metavar="N",
                      help="start a local cluster of N worker processes (the default: one per core)")
    farm.add_argument("--resume", action="store_true",
                      help="skip frames the manifest of an earlier run of the same job lists as done")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..distributed import command

    if command.wanted(args):
        return command.run(args)
    # Validate everything cheap before loading Mitsuba and the scene.
    from ..imageio import check_output_path, write_image
    try:
        out = check_output_path(args.output)
    except ValueError as e:
        raise UsageError(str(e)) from None
    overrides = settings.from_args(args)
    if overrides.get("aovs") and out.suffix.lower() == ".png":
        raise UsageError(f"AOVs ({','.join(overrides['aovs'])}) need an .exr output; '{out}' is a PNG")

    import drjit as dr

    from ..integrators.film import channel_names

    variant = use_variant(args.variant)

    options = LoadOptions(integrator=settings.to_mitsuba(overrides), resolution=args.resolution, camera=args.camera,
                          frame=args.frame)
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

    progress = _Progress(quiet=args.quiet)
    t0 = time.perf_counter()
    try:
        with progress.catch_interrupt():
            image = integrator.render(scene, sensor, seed=args.seed, spp=spp, progress=progress)
            dr.eval(image)
    except RenderCancelled as e:
        progress.close()
        print(f"whitted: interrupted: {e}; no output was written", file=sys.stderr)
        return 130
    elapsed = time.perf_counter() - t0
    progress.close()

    pixels = image.numpy()
    channels = channel_names(film, integrator.config.aovs)
    write_image(out, pixels, channels)
    stats = integrator.stats
    if not args.quiet:
        per_pixel = stats.primary / (width * height)
        passes = f", {stats.passes} passes" if stats.passes > 1 else ""
        print(f"{args.scene}: {width}x{height}, {per_pixel:.3g} samples/pixel ({integrator.pattern.name}), {variant}, "
              f"{elapsed:.2f} s{passes}, {stats.rays:,} rays, {stats.rays / elapsed / 1e6:.1f} M rays/s -> {out}")
    return 0


class _Progress:
    """A progress bar over the render (shown after half a second), and Ctrl-C as a request to stop.

    The first Ctrl-C asks the integrator to stop after its current pass; a second one interrupts
    at once. Either way nothing is written.
    """

    def __init__(self, quiet: bool):
        self.bar = None
        self.quiet = quiet
        self.stop = False

    def __call__(self, fraction: float) -> bool:
        if not self.quiet:
            if self.bar is None:
                from tqdm import tqdm

                self.bar = tqdm(total=1000, desc="rendering", delay=0.5, leave=False,
                                bar_format="{desc} {percentage:3.0f}%|{bar}| {elapsed}<{remaining}")
            self.bar.update(int(fraction * 1000) - self.bar.n)
        return self.stop

    @contextlib.contextmanager
    def catch_interrupt(self):
        def handler(signum, frame):
            if self.stop:
                raise KeyboardInterrupt
            self.stop = True
            print("\nwhitted: stopping after the current pass (Ctrl-C again to abort now)", file=sys.stderr)

        try:
            previous = signal.signal(signal.SIGINT, handler)
        except ValueError:  # not the main thread
            yield
            return
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, previous)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
