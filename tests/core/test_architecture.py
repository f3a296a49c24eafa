"""The shape of the code (issue 9): no import cycles, one way into the validation suite, an import
of the package that only registers plugins, and a distribution without a top-level ``validation``."""

from __future__ import annotations

import ast
import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import mitsuba as mi
import pytest

from whitted_plugin import backend, registry
from whitted_plugin.errors import UnsupportedVariant

ROOT = Path(__file__).resolve().parents[2]
SPAWNING = ("subprocess", "multiprocessing", "pty")


def _import_graph():
    spec = importlib.util.spec_from_file_location("_import_graph", ROOT / "scripts" / "import_graph.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


GRAPH = _import_graph()


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return GRAPH.edges(ROOT)


def test_no_import_cycles(graph):
    assert GRAPH.cycles(graph) == []


def test_only_the_validate_command_imports_the_validation_suite(graph):
    importers = {a for a, targets in graph.items() if a.startswith("whitted_plugin")
                 for b in targets if b == "validation" or b.startswith("validation.")}
    assert importers == {"whitted_plugin.cli.validate"}


def test_nothing_imports_validation_by_its_folder_name():
    """The suite is installed as whitted_plugin.validation; ``import validation`` would load a second copy."""
    offenders = []
    for folder in ("whitted_plugin", "validation", "blender_addon", "tests", "scripts"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                         else [node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0 else [])
                offenders += [f"{path.relative_to(ROOT)}: {n}" for n in names if n.split(".")[0] == "validation"]
    assert offenders == []


def _imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
    return found


def test_nothing_the_package_import_reaches_can_start_a_process(graph):
    """Every module ``import whitted_plugin`` can reach (deferred imports included) is free of
    subprocess and multiprocessing; the three that make up the import are named to be sure."""
    reach, todo = set(), ["whitted_plugin"]
    while todo:
        m = todo.pop()
        if m not in reach:
            reach.add(m)
            todo += graph[m]
    assert {"whitted_plugin", "whitted_plugin.backend", "whitted_plugin.registry"} <= reach
    files = GRAPH.modules(ROOT)
    spawning = {m: sorted(_imports(files[m]) & set(SPAWNING)) for m in sorted(reach)}
    assert {m: s for m, s in spawning.items() if s} == {}


def _python(code: str, env: dict | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    environ = {k: v for k, v in os.environ.items() if k != "DRJIT_LIBLLVM_PATH"}
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env={**environ, **(env or {})},
                          capture_output=True, text=True, timeout=timeout)


# Run in a fresh interpreter: every way of starting a process raises, and the environment is compared.
_GUARD = """
import os, subprocess, json
def _refuse(*a, **k):
    raise AssertionError("a process was started")
subprocess.Popen = _refuse
for name in ("system", "popen", "fork", "forkpty", "posix_spawn", "posix_spawnp", "execv", "execve", "spawnv"):
    if hasattr(os, name):
        setattr(os, name, _refuse)
"""


def test_import_after_set_variant_registers_for_it_and_changes_nothing_else():
    code = _GUARD + """
import mitsuba as mi
mi.set_variant("llvm_ad_rgb")
env = dict(os.environ)
import whitted_plugin
assert dict(os.environ) == env, "the environment changed"
assert mi.variant() == "llvm_ad_rgb", mi.variant()
assert isinstance(mi.load_dict({"type": "whitted"}), mi.Integrator)
assert isinstance(mi.load_dict({"type": "whitted_bsdf"}), mi.BSDF)
print("ok")
"""
    proc = _python(code)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stdout + proc.stderr


def test_import_without_a_variant_takes_the_one_drjit_reports():
    code = _GUARD + """
import mitsuba as mi, drjit as dr
assert mi.variant() is None
env = dict(os.environ)
import whitted_plugin
assert dict(os.environ) == env, "the environment changed"
want = "cuda_ad_rgb" if dr.has_backend(dr.JitBackend.CUDA) else "llvm_ad_rgb"
assert mi.variant() == want, (mi.variant(), want)
assert isinstance(mi.load_dict({"type": "whitted"}), mi.Integrator)
print(json.dumps(mi.variant()))
"""
    proc = _python(code)
    assert proc.returncode == 0, proc.stdout + proc.stderr


OLD_LLVM = "/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1"


@pytest.mark.skipif(not Path(OLD_LLVM).exists(), reason=f"needs an old libLLVM at {OLD_LLVM}")
@pytest.mark.parametrize("set_first", [False, True], ids=["no variant", "llvm_ad_rgb set first"])
def test_libllvm_15_is_refused_with_what_to_install_instead_of_aborting(set_first):
    """Dr.Jit accepts LLVM 15, whose first kernel aborts the process: the import refuses it first."""
    code = "import mitsuba as mi\n" + ('mi.set_variant("llvm_ad_rgb")\n' if set_first else "") + _TRY_IMPORT
    proc = _python(code, env={"DRJIT_LIBLLVM_PATH": OLD_LLVM})
    assert proc.returncode == 0, proc.stdout + proc.stderr  # 134 would be LLVM's abort
    assert proc.stdout.startswith("refused: BackendError") and "libLLVM 15" in proc.stdout, proc.stdout
    assert "apt-get install libllvm19" in proc.stdout


# (BackendError cannot be imported first: importing any part of the package runs the import tested.)
# Without a variant the import itself succeeds and keeps the reason; set_variant() raises it.
_TRY_IMPORT = """
try:
    import whitted_plugin
    assert (whitted_plugin.backend_problem is None) == (mi.variant() is not None)
    whitted_plugin.set_variant()
except Exception as e:
    print("refused:", type(e).__name__, e)
else:
    print("imported", mi.variant())
"""


@pytest.mark.skipif(not Path(OLD_LLVM).exists(), reason=f"needs an old libLLVM at {OLD_LLVM}")
def test_the_cli_reports_a_missing_backend_in_one_line_and_info_still_reads():
    env = {**os.environ, "DRJIT_LIBLLVM_PATH": OLD_LLVM}
    scene = str(ROOT / "usd_scenes" / "whitted_1980.usda")
    cli = [sys.executable, "-m", "whitted_plugin.cli.main"]
    r = subprocess.run([*cli, "render", scene, "-o", "/tmp/never-written.png"], capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "libLLVM 15" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    r = subprocess.run([*cli, "info", scene], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0 and "cameras (1)" in r.stdout, r.stdout + r.stderr


def test_a_missing_libllvm_is_explained():
    proc = _python("import mitsuba as mi\n" + _TRY_IMPORT, env={"DRJIT_LIBLLVM_PATH": "/nonexistent/libLLVM.so"})
    assert proc.returncode == 0, proc.stdout + proc.stderr
    if proc.stdout.startswith("imported cuda"):
        pytest.skip("a CUDA device is usable here, so a missing libLLVM is no error")
    assert proc.stdout.startswith("refused: BackendError"), proc.stdout
    assert "DRJIT_LIBLLVM_PATH" in proc.stdout and "apt-get install libllvm19" in proc.stdout


def test_the_backend_file_loads_on_its_own_and_reports_what_drjit_uses():
    """As the Blender add-on loads it: without the package, so without choosing a variant."""
    code = """
import importlib.util, sys
spec = importlib.util.spec_from_file_location("_standalone_backend", "whitted_plugin/backend.py")
mod = sys.modules[spec.name] = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mod)
assert "whitted_plugin" not in sys.modules
import mitsuba as mi
r = mod.probe()
assert mi.variant() is None
print(r.llvm_version, r.llvm_path, r.cuda)
"""
    proc = _python(code)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    version, path, _ = proc.stdout.split()
    assert int(version) >= backend.MIN_LLVM and "libLLVM" in path


@pytest.mark.parametrize("variant", ["scalar_rgb", "scalar_spectral", "llvm_ad_spectral", "llvm_ad_mono_polarized"])
def test_unsupported_variants_are_refused_in_one_line_that_names_them(variant):
    with pytest.raises(UnsupportedVariant) as err:
        registry.check_variant(variant)
    assert variant in str(err.value) and "\n" not in str(err.value)
    import whitted_plugin

    before = mi.variant()
    with pytest.raises(UnsupportedVariant, match=variant):
        whitted_plugin.set_variant(variant)
    assert mi.variant() == before, "a refused variant must not become the active one"


def test_registering_in_a_scalar_variant_is_refused():
    proc = _python("import mitsuba as mi\nmi.set_variant('scalar_rgb')\nimport whitted_plugin\n")
    assert proc.returncode != 0
    assert "UnsupportedVariant" in proc.stderr and "'scalar_rgb'" in proc.stderr.strip().splitlines()[-1]


def test_the_distribution_installs_validation_inside_the_package(tmp_path):
    """What a wheel (the add-on's among them) would hold: setuptools' build_py of a copy of the
    sources, the step that fills a wheel. No top-level ``validation``, the suite under the package."""
    src = tmp_path / "src"
    src.mkdir()
    for name in ("setup.py", "pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for folder in ("whitted_plugin", "validation"):
        shutil.copytree(ROOT / folder, src / folder, ignore=ignore)
    lib = tmp_path / "lib"
    proc = subprocess.run([sys.executable, "setup.py", "-q", "build_py", "--build-lib", str(lib)], cwd=src,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert sorted(p.name for p in lib.iterdir()) == ["whitted_plugin"]
    assert (lib / "whitted_plugin" / "validation" / "cases" / "against_mitsuba.py").is_file()
    assert (lib / "whitted_plugin" / "reference.py").is_file()
