"""``whitted render ... --frames | --tiles | --scheduler | --workers | --resume``: the render
command on a Dask cluster (the options are defined in :mod:`whitted_plugin.cli.render`)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .. import settings
from ..cli.errors import UsageError
from . import cluster, frames, job
from .tasks import FrameTask

OPTIONS = ("frames", "tiles", "scheduler", "workers", "resume")


def wanted(args: argparse.Namespace) -> bool:
    """Whether the command line asks for a distributed render."""
    return any(getattr(args, name, None) for name in OPTIONS)


def _render_job(args: argparse.Namespace) -> job.RenderJob:
    from ..imageio import check_output_path

    if args.frames is not None and args.frame is not None:
        raise UsageError("--frame and --frames cannot be combined (--frames 12 renders frame 12)")
    if args.scheduler is not None and args.workers is not None:
        raise UsageError("--scheduler and --workers cannot be combined (--workers starts a local cluster)")
    try:
        numbers = frames.parse_frames(args.frames) if args.frames is not None else [args.frame]
        frames.check_pattern(args.output, numbers if args.frames is not None else [])
        out = check_output_path(args.output).resolve()
    except ValueError as e:
        raise UsageError(str(e)) from None
    scene = Path(args.scene)
    if "#" in scene.name:  # one file per frame (e.g. the Blender add-on's export): check the first
        if args.frames is None:
            raise UsageError(f"scene '{args.scene}' names one file per frame: give --frames")
        first = frames.frame_path(scene, numbers[0])
        if not first.is_file():
            raise UsageError(f"cannot read scene '{first}' (frame {numbers[0]} of '{args.scene}'): no such file")
    elif not scene.is_file():
        raise UsageError(f"cannot read scene '{args.scene}': {'not a file' if scene.exists() else 'no such file'}")
    overrides = settings.from_args(args)
    if overrides.get("aovs") and out.suffix.lower() == ".png":
        raise UsageError(f"AOVs ({','.join(overrides['aovs'])}) need an .exr output; '{out}' is a PNG")
    integrator = tuple(sorted(settings.to_mitsuba(overrides).items()))
    base = FrameTask(scene=str(scene.resolve()), frame=None, integrator=integrator, variant=args.variant,
                     resolution=args.resolution, camera=args.camera, seed=args.seed, spp=args.spp)
    return job.RenderJob(base, numbers, str(out), frames.manifest_path(out), tiles=args.tiles or 1,
                         resume=args.resume)


def run(args: argparse.Namespace) -> int:
    """Run the distributed render the arguments describe; the exit status."""
    render_job = _render_job(args)
    workers = args.workers if args.scheduler is not None or args.workers else (os.cpu_count() or 1)
    bar = None
    try:
        with cluster.connect(args.scheduler, workers) as client:
            link = cluster.dashboard(client)
            if link and not args.quiet:
                print(f"whitted: Dask dashboard at {link}")
            total = len(render_job.frames) * max(1, render_job.tiles)
            if not args.quiet:
                from tqdm import tqdm

                unit = "band" if render_job.tiles > 1 else "frame"
                bar = tqdm(total=total, desc="rendering", unit=unit, leave=False)
            summary = job.run(client, render_job, on_task=(lambda r: bar.update(1)) if bar is not None else None)
    except cluster.ClusterError as e:
        raise UsageError(str(e)) from None
    except job.JobInputError as e:
        _close(bar)
        raise UsageError(str(e)) from None
    except job.JobError as e:
        _close(bar)
        print(f"whitted: error: {e}; the finished frames are kept, --resume continues", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        _close(bar)
        print("whitted: interrupted; every task was cancelled, the frames written are complete "
              "(--resume continues)", file=sys.stderr)
        return 130
    _close(bar)
    if not args.quiet:
        _print_summary(args, render_job, summary)
    return 0


def _close(bar) -> None:
    if bar is not None:
        bar.close()


def _print_summary(args, render_job: job.RenderJob, summary: job.JobSummary) -> None:
    done, skipped = len(summary.frames_done), len(summary.frames_skipped)
    line = (f"{args.scene}: {done} frame{'s' if done != 1 else ''} in {summary.seconds:.2f} s"
            f"{f' ({render_job.tiles} bands each)' if render_job.tiles > 1 else ''}, {summary.rays:,} rays")
    if skipped:
        line += f", {skipped} already done (skipped)"
    print(line + f" -> {render_job.output}; manifest {render_job.manifest}")
    for name, w in sorted(summary.workers.items()):
        rate = w.rays / w.seconds / 1e6 if w.seconds > 0 else 0.0
        print(f"  {name}: {w.tasks} task{'s' if w.tasks != 1 else ''}, {w.seconds:.2f} s rendering, "
              f"{w.rays:,} rays, {rate:.1f} M rays/s")
