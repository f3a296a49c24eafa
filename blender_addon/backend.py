"""Which Dr.Jit backends work here, asked without importing Dr.Jit (or Mitsuba).

``whitted_plugin.backend.probe()`` answers it, but importing ``whitted_plugin.backend`` runs the
package's ``__init__``, which picks a Mitsuba variant and raises when there is none. So the
module file is loaded on its own: the preferences can say what is missing, and the engine refuses
to render with that message, without Blender ever loading Dr.Jit onto a libLLVM that would abort it.
"""

import importlib.util
import os
import sys

_report = None
_module = None


def _backend_module():
    global _module
    if _module is None:
        spec = importlib.util.find_spec("whitted_plugin")
        if spec is None or not spec.submodule_search_locations:
            raise ImportError("the whitted_plugin package is not installed (reinstall the add-on)")
        path = os.path.join(next(iter(spec.submodule_search_locations)), "backend.py")
        file_spec = importlib.util.spec_from_file_location("_whitted_render_backend", path)
        module = importlib.util.module_from_spec(file_spec)
        sys.modules[file_spec.name] = module
        file_spec.loader.exec_module(module)
        _module = module
    return _module


def report(refresh: bool = False):
    """The cached ``BackendReport`` (libLLVM path and version, CUDA usable)."""
    global _report
    if _report is None or refresh:
        _report = _backend_module().probe()
    return _report


def problem(choice: str = "AUTO") -> str | None:
    """None when the chosen backend can run, else the message that says what to install."""
    try:
        rep = report()
        mod = _backend_module()
    except ImportError as e:
        return str(e)
    if choice == "CUDA" and not rep.cuda:
        return ("The CUDA backend needs an NVIDIA GPU with its driver (libcuda and nvidia-smi); none is usable. "
                "Choose the CPU backend, or install the NVIDIA driver.")
    if choice == "CPU" and not rep.llvm:
        return mod.no_backend_message(rep).replace("and no NVIDIA GPU is usable. ", "")
    if not rep.llvm and not rep.cuda:
        return mod.no_backend_message(rep)
    return None


def variant(choice: str = "AUTO") -> str:
    rep = report()
    if choice == "CUDA" or (choice == "AUTO" and rep.cuda):
        return "cuda_ad_rgb"
    return "llvm_ad_rgb"


def describe() -> list[str]:
    """Lines for the preferences panel."""
    try:
        rep = report()
        mod = _backend_module()
    except ImportError as e:
        return [str(e)]
    if rep.llvm:
        llvm = f"LLVM (CPU): libLLVM {rep.llvm_version} found at {rep.llvm_path}"
    elif rep.llvm_version is not None:
        llvm = f"LLVM (CPU): libLLVM {rep.llvm_version} at {rep.llvm_path} is too old (needs {mod.MIN_LLVM} or newer)"
    else:
        llvm = "LLVM (CPU): no libLLVM found"
    cuda = "CUDA (GPU): usable" if rep.cuda else "CUDA (GPU): no usable NVIDIA GPU"
    lines = [llvm, cuda]
    if not rep.llvm and not rep.cuda:
        lines.append(mod.no_backend_message(rep))
    return lines
