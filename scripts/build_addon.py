"""Build the Blender extension zip for linux-x64, with the wheels it needs, without a Blender binary.

    .venv/bin/python scripts/build_addon.py [--output-dir build/blender_addon] [--offline]

1. ``pip download`` the mitsuba and drjit wheels pinned in requirements.lock (manylinux x86_64,
   CPython 3.11, Blender 5.0's Python), and ``pip wheel`` this project's own package
   (``whitted_plugin``) from the repository; usd-core is left out, Blender has its own ``pxr``.
2. Stage ``blender_addon/`` with the wheels and list them in its ``blender_manifest.toml``.
3. Run the extension CLI that the bpy wheel carries (``blender_ext.py build``), which validates the
   manifest and writes ``whitted_render-<version>.zip``.

Prints the zip's path on the last line. Install it with Edit > Preferences > Get Extensions >
Install from Disk, or ``blender --command extension install-file -r user_default ZIP``.
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ADDON = ROOT / "blender_addon"
BUNDLED = ("mitsuba", "drjit")  # from requirements.lock
PLATFORM = ["--platform", "manylinux_2_28_x86_64", "--python-version", "3.11", "--implementation", "cp",
            "--only-binary=:all:"]


def pinned(name: str) -> str:
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        m = re.match(rf"^{re.escape(name)}==(\S+)", line.strip())
        if m:
            return m.group(1)
    raise SystemExit(f"build_addon: {name} is not pinned in requirements.lock")


def blender_ext_cli() -> Path:
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("build_addon: the bpy module is not installed (it carries the extension CLI); run make setup")
    base = Path(next(iter(spec.submodule_search_locations)))
    found = sorted(base.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        raise SystemExit(f"build_addon: no blender_ext.py under {base}")
    return found[-1]


def run(cmd: list[str]) -> None:
    print("+", " ".join(map(str, cmd)), flush=True)
    subprocess.run([str(c) for c in cmd], check=True)


def fetch_wheels(wheels: Path, offline: bool) -> list[Path]:
    wheels.mkdir(parents=True, exist_ok=True)
    reqs = [f"{name}=={pinned(name)}" for name in BUNDLED]
    have = [next(iter(wheels.glob(f"{name}-{pinned(name)}-*.whl")), None) for name in BUNDLED]
    if not all(have):
        if offline:
            raise SystemExit(f"build_addon: --offline, but {', '.join(reqs)} are not all in {wheels}")
        run([sys.executable, "-m", "pip", "download", "--no-deps", "-q", *PLATFORM, "-d", wheels, *reqs])
    for old in wheels.glob("whitted_plugin-*.whl"):
        old.unlink()
    run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", wheels, ROOT])
    out = [next(wheels.glob(f"{name}-{pinned(name)}-*.whl")) for name in BUNDLED]
    return [*out, next(wheels.glob("whitted_plugin-*.whl"))]


def stage_addon(stage: Path, wheels: list[Path]) -> None:
    if stage.exists():
        shutil.rmtree(stage)
    shutil.copytree(ADDON, stage, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", ".*"))
    (stage / "wheels").mkdir()
    for w in wheels:
        shutil.copy2(w, stage / "wheels" / w.name)
    manifest = stage / "blender_manifest.toml"
    listed = ",\n".join(f'  "./wheels/{w.name}"' for w in wheels)
    text, n = re.subn(r"(?m)^wheels = \[\]$", f"wheels = [\n{listed},\n]", manifest.read_text())
    if n != 1:
        raise SystemExit("build_addon: blender_manifest.toml must hold one line `wheels = []`")
    manifest.write_text(text)


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--output-dir", type=Path, default=ROOT / "build" / "blender_addon")
    ap.add_argument("--offline", action="store_true", help="use only wheels already downloaded")
    args = ap.parse_args(argv)
    out = args.output_dir.resolve()
    wheels = fetch_wheels(out / "wheels", args.offline)
    stage = out / "stage" / "whitted_render"
    stage_addon(stage, wheels)
    version = re.search(r'(?m)^version = "([^"]+)"', (ADDON / "blender_manifest.toml").read_text()).group(1)
    zip_path = out / f"whitted_render-{version}-linux_x64.zip"
    zip_path.unlink(missing_ok=True)
    run([sys.executable, blender_ext_cli(), "build", "--source-dir", stage, "--output-filepath", zip_path])
    print(zip_path)
    return zip_path


if __name__ == "__main__":
    main()
