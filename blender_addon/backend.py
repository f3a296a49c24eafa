"""Which Dr.Jit backends work here, and what to install when none does.

The answer is Dr.Jit's own (``whitted_plugin.backend.probe()``: ``drjit.has_backend`` and the
version of the libLLVM it loaded). That module is loaded as a file of its own: importing
``whitted_plugin.backend`` would run the package's ``__init__``, which sets a Mitsuba variant and
raises when there is none, and the preferences must be able to say what is missing instead. Asking
loads Dr.Jit and its libLLVM but compiles nothing, so a libLLVM 15 (whose first kernel would abort
Blender) is only reported, and the engine refuses to render with that message. Dr.Jit looks for
libLLVM once per session: after installing one, restart Blender.
"""

import os

from . import package_files

_report = None

RESTART = "Dr.Jit looks for libLLVM once per session: restart Blender after installing it."


def _backend_module():
    return package_files.load("backend.py", "_whitted_render_backend")


def report(refresh: bool = False):
    """The cached ``BackendReport`` (libLLVM version and path, CUDA usable)."""
    global _report
    if _report is None or refresh:
        _report = _backend_module().probe()
    return _report


def problem(choice: str = "AUTO") -> str | None:
    """None when the chosen backend can run, else the message that says what to install."""
    try:
        rep, mod = report(), _backend_module()
    except ImportError as e:
        return str(e)
    if choice == "CUDA" and not rep.cuda:
        return ("The CUDA backend needs an NVIDIA GPU with its driver, and Dr.Jit finds none. "
                "Choose the CPU backend, or install the NVIDIA driver.")
    if choice == "CPU" and not rep.llvm:
        return mod.llvm_message(rep)
    if not rep.llvm and not rep.cuda:
        return mod.no_backend_message(rep)
    return None


def variant(choice: str = "AUTO") -> str:
    if choice == "CUDA" or (choice == "AUTO" and report().cuda):
        return "cuda_ad_rgb"
    return "llvm_ad_rgb"


def describe() -> list[str]:
    """Lines for the preferences panel."""
    try:
        rep, mod = report(), _backend_module()
    except ImportError as e:
        return [str(e)]
    where = f" at {rep.llvm_path}" if rep.llvm_path else ""
    if rep.llvm:
        llvm = f"LLVM (CPU): libLLVM {rep.llvm_version} found{where}"
    elif rep.llvm_version is not None:
        llvm = f"LLVM (CPU): libLLVM {rep.llvm_version}{where} is too old (needs {mod.MIN_LLVM} or newer)"
    elif os.environ.get("DRJIT_LIBLLVM_PATH"):
        llvm = f"LLVM (CPU): DRJIT_LIBLLVM_PATH names {os.environ['DRJIT_LIBLLVM_PATH']}, which Dr.Jit cannot load"
    else:
        llvm = "LLVM (CPU): Dr.Jit finds no libLLVM"
    cuda = "CUDA (GPU): usable" if rep.cuda else "CUDA (GPU): no usable NVIDIA GPU"
    lines = [llvm, cuda]
    if not rep.llvm and not rep.cuda:
        lines += [mod.no_backend_message(rep), RESTART]
    return lines
