"""Which Dr.Jit backends work on this machine, and which Mitsuba variant to use by default.

Dr.Jit 1.5's LLVM backend needs libLLVM 16 or newer: with Debian 12's default 14 or 15 the
first kernel aborts the whole process (``LLVM ERROR: Cannot select ... fminimum``), and Dr.Jit's
own version check accepts 15. So the library is chosen here, before Dr.Jit is imported, and a
missing one becomes a clear error instead of an abort.
"""

from __future__ import annotations

import ctypes.util
import glob
import os
import re
import shutil
import subprocess
from dataclasses import dataclass

MIN_LLVM = 16
LLVM_HINT = "install libLLVM 16 or newer, e.g. `apt-get install libllvm19` on Debian 12"


@dataclass(frozen=True)
class BackendReport:
    """What was found: the libLLVM used by Dr.Jit, its major version, and whether CUDA is usable."""

    llvm_path: str | None
    llvm_version: int | None
    cuda: bool

    @property
    def llvm(self) -> bool:
        return self.llvm_version is not None and self.llvm_version >= MIN_LLVM


def _llvm_major(path: str) -> int | None:
    """Major version from a library name: libLLVM-15.so.1, libLLVM.so.19.1, libLLVM-14.0.6.so.1."""
    m = re.search(r"libLLVM(?:-|\.so\.)(\d+)", os.path.basename(path))
    return int(m.group(1)) if m else None


def find_libllvm() -> tuple[str | None, int | None]:
    """The newest libLLVM shared library on the system (or the one DRJIT_LIBLLVM_PATH names)."""
    forced = os.environ.get("DRJIT_LIBLLVM_PATH")
    if forced:
        # The user's choice is trusted when its name does not tell the version.
        return forced, _llvm_major(os.path.realpath(forced)) or _llvm_major(forced) or MIN_LLVM
    dirs = ["/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib64", "/usr/lib",
            "/usr/local/lib", *glob.glob("/usr/lib/llvm-*/lib")]
    found: dict[str, int] = {}
    for d in dirs:
        for path in glob.glob(os.path.join(d, "libLLVM*.so*")):
            v = _llvm_major(path)
            if v is not None:
                found[os.path.realpath(path)] = v
    if not found:
        return None, None
    path = max(found, key=lambda p: (found[p], len(p)))
    return path, found[path]


def cuda_usable() -> bool:
    """True when an NVIDIA driver answers (libcuda loads and nvidia-smi lists a GPU)."""
    if ctypes.util.find_library("cuda") is None and not glob.glob("/usr/lib/*/libcuda.so*"):
        return False
    smi = shutil.which("nvidia-smi")
    if smi is None:
        return True
    try:
        out = subprocess.run([smi, "-L"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return out.returncode == 0 and "GPU" in out.stdout


def probe() -> BackendReport:
    """Detect the backends without importing Dr.Jit."""
    path, version = find_libllvm()
    return BackendReport(path, version, cuda_usable())


def configure_llvm(report: BackendReport) -> None:
    """Point Dr.Jit at a good libLLVM before it loads (it would otherwise take whatever it finds)."""
    if report.llvm and "DRJIT_LIBLLVM_PATH" not in os.environ:
        os.environ["DRJIT_LIBLLVM_PATH"] = report.llvm_path  # type: ignore[assignment]


def default_variant(report: BackendReport) -> str:
    """``cuda_ad_rgb`` on a usable NVIDIA GPU, else ``llvm_ad_rgb``."""
    if report.cuda:
        return "cuda_ad_rgb"
    if report.llvm:
        return "llvm_ad_rgb"
    raise BackendError(no_backend_message(report))


def no_backend_message(report: BackendReport) -> str:
    if report.llvm_version is None:
        found = "no libLLVM was found"
    else:
        found = f"only libLLVM {report.llvm_version} was found ({report.llvm_path})"
    return (f"No usable Dr.Jit backend: {found}, and no NVIDIA GPU is usable. "
            f"Dr.Jit's CPU backend needs libLLVM >= {MIN_LLVM}: {LLVM_HINT}.")


class BackendError(RuntimeError):
    """No Dr.Jit backend can run on this machine; the message says what to install."""
