"""Plugin registration across variants."""

from __future__ import annotations

import mitsuba as mi
import pytest

import whitted_plugin
from whitted_plugin import backend


def test_import_picks_a_working_variant_and_registers_both_plugins():
    assert mi.variant() == "llvm_ad_rgb"
    assert isinstance(mi.load_dict({"type": "whitted"}), mi.Integrator)
    assert isinstance(mi.load_dict({"type": "whitted_bsdf"}), mi.BSDF)


def test_register_again_after_a_variant_switch():
    mi.set_variant("llvm_ad_mono")
    whitted_plugin.register()
    b = mi.load_dict({"type": "whitted_bsdf"})
    assert b.variant_name() == "llvm_ad_mono"
    with pytest.raises(RuntimeError, match="rgb"):
        mi.load_dict({"type": "whitted"})  # the integrator is RGB only, and says so
    whitted_plugin.set_variant("llvm_ad_rgb")
    assert mi.load_dict({"type": "whitted"}).variant_name() == "llvm_ad_rgb"


def test_backend_probe_finds_llvm_16_or_newer_here():
    report = backend.probe()
    assert report.llvm, backend.no_backend_message(report)
    assert backend.default_variant(report) in ("llvm_ad_rgb", "cuda_ad_rgb")


def test_missing_llvm_is_explained_with_what_to_install():
    msg = backend.no_backend_message(backend.BackendReport(llvm_path="/usr/lib/libLLVM-15.so", llvm_version=15,
                                                            cuda=False))
    assert "libLLVM 15" in msg and "apt-get install libllvm19" in msg
