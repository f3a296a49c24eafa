"""Frame ranges, frame file names and the manifest's resume rule (no cluster needed)."""

from __future__ import annotations

import pytest

from whitted_plugin.distributed.frames import check_pattern, frame_path, manifest_path, parse_frames
from whitted_plugin.distributed.manifest import Manifest


def test_frame_ranges():
    assert parse_frames("1-240")[::60] == [1, 61, 121, 181]
    assert parse_frames("1-9:2,20,3") == [1, 3, 5, 7, 9, 20]
    assert parse_frames("12") == [12]
    for bad in ("9-1", "1-5:0", "a-b", "1-"):
        with pytest.raises(ValueError, match="bad frame range"):
            parse_frames(bad)


def test_frame_file_names():
    assert frame_path("out/f_####.exr", 7).name == "f_0007.exr"
    assert frame_path("f_#.exr", 1234).name == "f_1234.exr"  # wider than the run: not cut
    assert frame_path("f_####.exr", 12.5).name == "f_0012.5.exr"
    assert manifest_path("out/f_####.exr").name == "f.manifest.json"
    check_pattern("single.exr", [1])
    with pytest.raises(ValueError, match="needs '#'"):
        check_pattern("single.exr", [1, 2])
    with pytest.raises(ValueError, match="runs of '#'"):
        check_pattern("f_##_##.exr", [1, 2])


def test_manifest_resumes_only_the_same_job_with_its_files(tmp_path):
    job = {"scene": "/s.usda", "spp": 4}
    frame = tmp_path / "f_0001.exr"
    frame.write_bytes(b"done")
    first = Manifest(tmp_path / "f.manifest.json", job)
    first.add(1, {"file": str(frame)})
    first.add(2, {"file": str(tmp_path / "f_0002.exr")})  # listed, but its file is gone
    again = Manifest.resume(tmp_path / "f.manifest.json", job)
    assert again.done(1) and not again.done(2) and not again.done(3)
    other = Manifest.resume(tmp_path / "f.manifest.json", {**job, "spp": 8})
    assert not other.done(1)
