"""Which Dr.Jit backend can run here, asked of Dr.Jit itself, and which Mitsuba variant to use.

Dr.Jit finds libLLVM on its own: the file ``DRJIT_LIBLLVM_PATH`` names if it is set (and nothing
else), else ``libLLVM.so`` on the loader's path, else the newest of
``/usr/lib/{x86_64-linux-gnu,aarch64-linux-gnu,wsl/lib}/libLLVM*.so.*`` (ordered by version
number, real files before symbolic links). So on Debian 12 with ``libllvm19`` beside the default
14 and 15 it loads 19; nothing here points it anywhere.

What Dr.Jit does not check is the version its LLVM backend really needs: it accepts LLVM 15 (it
refuses 14), but with 15 the first kernel aborts the whole process (``LLVM ERROR: Cannot select
... fminimum``). So after Dr.Jit has loaded its library the version is read back
(``drjit.detail.llvm_version()``) and an LLVM older than :data:`MIN_LLVM` is refused with what to
install, a :class:`BackendError` instead of an abort.

Nothing here starts a process or changes the environment, and at load time this module imports
only the standard library, so the Blender add-on can load this file on its own, without the
package (whose import chooses a variant).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

MIN_LLVM = 16
LLVM_HINT = "install libLLVM 16 or newer, e.g. `apt-get install libllvm19` on Debian 12"


class BackendError(RuntimeError):
    """No Dr.Jit backend can run the chosen variant; the message says what to install."""


@dataclass(frozen=True)
class BackendReport:
    """What Dr.Jit found: the libLLVM it loaded and its major version, and whether CUDA is usable.

    ``llvm_version`` is None when Dr.Jit has no LLVM backend at all (no libLLVM it could load, or
    one older than 15, which it refuses itself); ``llvm_path`` is None where the loaded file cannot
    be told (outside Linux).
    """

    llvm_path: str | None
    llvm_version: int | None
    cuda: bool

    @property
    def llvm(self) -> bool:
        return self.llvm_version is not None and self.llvm_version >= MIN_LLVM


def _loaded_libllvm(major: int) -> str | None:
    """The libLLVM file mapped into this process (Linux: from /proc/self/maps), the one of ``major``
    first where a host application has loaded another."""
    paths = set()
    try:
        with open("/proc/self/maps") as f:
            for line in f:
                fields = line.split(None, 5)
                if len(fields) == 6 and os.path.basename(fields[5].strip()).startswith("libLLVM"):
                    paths.add(fields[5].strip())
    except OSError:
        return None
    paths = sorted(paths)
    for p in paths:
        if re.search(rf"libLLVM(?:-|\.so\.){major}\b", os.path.basename(p)):
            return p
    return paths[0] if paths else None


def llvm_version() -> int | None:
    """Major version of the libLLVM Dr.Jit loaded; None when its LLVM backend is unavailable."""
    import drjit as dr
    from drjit import detail

    if not dr.has_backend(dr.JitBackend.LLVM):
        return None
    major = int(detail.llvm_version()[0])
    return major if major > 0 else None


def cuda_usable() -> bool:
    """Whether Dr.Jit has a CUDA device."""
    import drjit as dr

    return bool(dr.has_backend(dr.JitBackend.CUDA))


def probe() -> BackendReport:
    """Ask Dr.Jit which backends it has (this loads Dr.Jit, and its libLLVM, but compiles nothing)."""
    version = llvm_version()
    path = _loaded_libllvm(version) if version is not None else None
    return BackendReport(path, version, cuda_usable())


def default_variant(report: BackendReport | None = None) -> str:
    """``cuda_ad_rgb`` where Dr.Jit has a CUDA device, else ``llvm_ad_rgb`` (libLLVM >= 16)."""
    report = report or probe()
    if report.cuda:
        return "cuda_ad_rgb"
    if report.llvm:
        return "llvm_ad_rgb"
    raise BackendError(no_backend_message(report))


def require(variant: str, report: BackendReport | None = None) -> None:
    """Raise :class:`BackendError` unless the backend of ``variant`` can run its kernels."""
    if variant.startswith("llvm_"):
        if report is None:  # (no CUDA query: it would initialise a GPU the variant does not use)
            version = llvm_version()
            report = BackendReport(None if version is None else _loaded_libllvm(version), version, False)
        if not report.llvm:
            raise BackendError(llvm_message(report))
    elif variant.startswith("cuda_") and not (report.cuda if report is not None else cuda_usable()):
        raise BackendError(f"the Mitsuba variant '{variant}' needs a CUDA device, and Dr.Jit finds none "
                           "(an NVIDIA GPU with its driver); use an llvm_ad_* variant")


def _llvm_found(report: BackendReport) -> str:
    if report.llvm_version is not None:
        where = f" ({report.llvm_path})" if report.llvm_path else ""
        return f"only libLLVM {report.llvm_version} was found{where}"
    forced = os.environ.get("DRJIT_LIBLLVM_PATH")
    if forced:
        return f"Dr.Jit cannot load the libLLVM that DRJIT_LIBLLVM_PATH names ({forced})"
    return "no libLLVM was found"


def llvm_message(report: BackendReport) -> str:
    """Why Dr.Jit's CPU backend cannot run, and what to install."""
    return f"Dr.Jit's CPU backend cannot run: {_llvm_found(report)}. It needs libLLVM >= {MIN_LLVM}: {LLVM_HINT}."


def no_backend_message(report: BackendReport) -> str:
    """Neither backend can run: why, and what to install."""
    return (f"No usable Dr.Jit backend: {_llvm_found(report)}, and no NVIDIA GPU is usable. "
            f"Dr.Jit's CPU backend needs libLLVM >= {MIN_LLVM}: {LLVM_HINT}.")
