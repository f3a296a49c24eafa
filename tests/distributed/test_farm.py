"""``whitted render --scheduler`` on a real Dask cluster: frames, bands, resume, a scene error and a
worker killed mid-task, each compared with the single-process ``whitted render`` of the same frame."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

from whitted_plugin.cli.main import main
from whitted_plugin.imageio import read_image

pytestmark = pytest.mark.xdist_group("distributed")  # one cluster per module, on one xdist worker

SMALL = ["--resolution", "32x24", "--aa", "grid", "--aa-grid", "2", "-q"]


def single_process(scene, out, frame: int, *options: str):
    """The frame as plain ``whitted render --frame`` renders it in this process."""
    assert main(["render", str(scene), "-o", str(out), "--frame", str(frame), *options]) == 0
    return read_image(out)


@pytest.fixture(scope="module")
def animation(tmp_path_factory, write_animation):
    """A 6-frame stage and its frames rendered one by one in this process."""
    folder = tmp_path_factory.mktemp("animation")
    scene = write_animation(folder / "anim.usda")
    refs = {f: single_process(scene, folder / f"ref_{f}.exr", f, *SMALL) for f in range(1, 7)}
    return scene, refs


def manifest(out_folder, name="f") -> dict:
    return json.loads((out_folder / f"{name}.manifest.json").read_text())


def test_six_frames_through_two_workers_equal_single_process_frames(cluster, animation, tmp_path):
    scene, refs = animation
    assert main(["render", str(scene), "-o", str(tmp_path / "f_####.exr"), "--frames", "1-6",
                 "--scheduler", cluster.address, *SMALL]) == 0
    for f, (ref, names) in refs.items():
        pixels, got_names = read_image(tmp_path / f"f_{f:04d}.exr")
        assert got_names == names and np.array_equal(pixels, ref), f"frame {f} differs"
    frames = manifest(tmp_path)["frames"]
    assert sorted(frames, key=int) == [str(f) for f in range(1, 7)]
    assert len({w for e in frames.values() for w in e["workers"]}) == 2  # both workers rendered
    assert all(e["rays"] > 0 for e in frames.values())


def test_frame_in_bands_equals_one_pass_image(cluster, write_animation, tmp_path):
    """Three bands of one frame, assembled, are the one-pass image bit for bit (an area light and
    jitter key random numbers by the sample's index in the image; test_tiles.py checks the other
    patterns in this process)."""
    scene = write_animation(tmp_path / "area.usda", area_light=True)
    options = ["--resolution", "32x24", "--aa", "jitter", "--aa-grid", "2", "--area-samples", "4", "--aov",
               "depth,normal", "-q"]
    ref, names = single_process(scene, tmp_path / "one.exr", 2, *options)
    assert main(["render", str(scene), "-o", str(tmp_path / "banded.exr"), "--frame", "2", "--tiles", "3",
                 "--scheduler", cluster.address, *options]) == 0
    pixels, got_names = read_image(tmp_path / "banded.exr")
    assert got_names == names and np.array_equal(pixels, ref)
    assert manifest(tmp_path, "banded")["frames"]["2"]["tasks"] == 3


def test_resume_skips_finished_frames(cluster, animation, tmp_path):
    scene, refs = animation
    out = str(tmp_path / "f_####.exr")
    assert main(["render", str(scene), "-o", out, "--frames", "1-3", "--scheduler", cluster.address, *SMALL]) == 0
    (tmp_path / "f_0002.exr").unlink()  # as if the job had been killed before frame 2 was written
    kept = {f: os.stat(tmp_path / f"f_{f:04d}.exr").st_mtime_ns for f in (1, 3)}
    assert main(["render", str(scene), "-o", out, "--frames", "1-4", "--resume", "--scheduler", cluster.address,
                 *SMALL]) == 0
    assert {f: os.stat(tmp_path / f"f_{f:04d}.exr").st_mtime_ns for f in (1, 3)} == kept  # not rendered again
    for f in (2, 4):
        assert np.array_equal(read_image(tmp_path / f"f_{f:04d}.exr")[0], refs[f][0])
    assert sorted(manifest(tmp_path)["frames"], key=int) == ["1", "2", "3", "4"]


def test_scene_error_is_reported_with_its_message_and_no_partial_file(cluster, animation, tmp_path, capsys):
    scene, _ = animation
    bad = tmp_path / "bad.usda"
    bad.write_text(scene.read_text().replace('(\n', '(\n    customLayerData = {\n        dictionary whitted = {\n'
                                             '            int max_depth = 0\n        }\n    }\n', 1))
    out = tmp_path / "out"
    out.mkdir()
    assert main(["render", str(bad), "-o", str(tmp_path / "single.exr"), "--frame", "1", *SMALL]) == 2
    expected = capsys.readouterr().err.strip()
    assert expected.startswith("whitted: error:") and "bad.usda" in expected
    assert main(["render", str(bad), "-o", str(out / "f_####.exr"), "--frames", "1-4", "--scheduler",
                 cluster.address, *SMALL]) == 2
    assert capsys.readouterr().err.strip() == expected
    assert not [p for p in out.iterdir() if p.suffix == ".exr" or p.name.startswith(".")]  # nothing partial


def test_validate_cases_in_parallel_give_the_serial_report(cluster, tmp_path):
    only = ["--only", "sphere_diffuse_ortho", "--only", "sphere_depth", "-q"]
    assert main(["validate", *only, "--report", str(tmp_path / "serial")]) == 0
    assert main(["validate", *only, "--report", str(tmp_path / "parallel"), "--scheduler", cluster.address]) == 0

    def cases(folder):
        return [{k: v for k, v in c.items() if k != "seconds"}
                for c in json.loads((tmp_path / folder / "results.json").read_text())["cases"]]

    serial = cases("serial")
    assert [c["name"] for c in serial] == ["sphere_diffuse_ortho", "sphere_depth"]
    assert cases("parallel") == serial


def test_killed_worker_task_reruns_and_job_completes(cluster, animation, tmp_path):
    """A worker is killed (SIGKILL) while it has a frame; Dask re-runs the frame on the other one.
    (Last in the module: it leaves one worker.)"""
    scene, refs = animation
    status = []
    thread = threading.Thread(target=lambda: status.append(main([
        "render", str(scene), "-o", str(tmp_path / "f_####.exr"), "--frames", "1-6", "--scheduler",
        cluster.address, *SMALL])))
    with cluster.client() as client:
        pids = client.run(os.getpid)  # {worker address: process id}
        thread.start()
        deadline = time.monotonic() + 30
        victim, keys = None, []
        while victim is None and time.monotonic() < deadline:
            busy = [(a, ks) for a, ks in client.processing().items() if any("whitted-" in k for k in ks)]
            victim, keys = busy[0] if busy else (None, [])
            time.sleep(0.01)
        assert victim is not None, "no task was seen running"
        lost = [int(k.split("-")[2]) for k in keys if k.startswith("whitted-")]  # whitted-TOKEN-FRAME-all
        os.kill(pids[victim], signal.SIGKILL)
        thread.join(timeout=60)
    assert status == [0]
    killed = next(p for p in cluster.workers if p.pid == pids[victim])
    assert killed.wait(timeout=10) == -signal.SIGKILL
    frames = manifest(tmp_path)["frames"]
    assert sorted(frames, key=int) == [str(f) for f in range(1, 7)]
    assert all(victim not in frames[str(f)]["workers"] for f in lost)  # its frames were re-run elsewhere
    for f, (ref, _) in refs.items():
        assert np.array_equal(read_image(tmp_path / f"f_{f:04d}.exr")[0], ref), f"frame {f} differs"
