"""Warnings grouped: one line per kind and text per stage, with the count and the first prims."""

from __future__ import annotations

import logging

import numpy as np

from whitted_plugin import usd
from whitted_plugin.cli.info import info_text

QUAD = """
def Mesh "ball{i}"
{{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [({i}, 0, 0), ({i}.5, 0, 0), ({i}.5, 0.5, 0), ({i}, 0.5, 0)]
}}
"""
LAMP = 'def DistantLight "sun"\n{\n    float inputs:intensity = 1\n}\n'


def _lines(caplog, kind: str) -> list[str]:
    return [r.getMessage() for r in caplog.records if f"[{kind}]" in r.getMessage()]


def test_thirty_identical_warnings_print_one_line(write_usda, caplog):
    """30 meshes with the fallback subdivision scheme: one logged line, the count and three prims."""
    path = write_usda("balls.usda", LAMP + "".join(QUAD.format(i=i) for i in range(30)))
    caplog.set_level(logging.WARNING, logger="whitted_plugin.usd")
    spec = usd.read(path)
    lines = _lines(caplog, "subdivision")
    assert len(lines) == 1, lines
    assert "30 prims: /ball0, /ball1, /ball2 and 27 more" in lines[0]
    assert len([w for w in spec.report.warnings if w.kind == "subdivision"]) == 30  # every prim is still listed
    info = info_text(spec).split("warnings (30):")[1].strip().splitlines()
    assert len(info) == 1 and "30 prims" in info[0], info


def test_builder_warning_after_the_read_is_logged_at_once(write_usda, caplog):
    spec = usd.read(write_usda("one.usda", LAMP + QUAD.format(i=0)))
    caplog.set_level(logging.WARNING, logger="whitted_plugin.usd")
    spec.report.warn("bsdf", "/x", "refused by Mitsuba")
    assert _lines(caplog, "bsdf") == [f"whitted: warning: {spec.file}: [bsdf] /x: refused by Mitsuba"]


def test_normals_with_element_size_are_read_with_a_warning(write_usda):
    """``elementSize = 24`` on indexed normals: pxr's flattening fails; the normals are still used."""
    body = LAMP + """
def Mesh "tile"
{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]
    uniform token subdivisionScheme = "none"
    normal3f[] primvars:normals = [(0, 0, 1), (0, 0.6, 0.8)] (
        interpolation = "faceVarying"
        elementSize = 24
    )
    int[] primvars:normals:indices = [0, 1, 1, 0]
}
"""
    spec = usd.read(write_usda("normals.usda", body))
    (mesh,) = spec.shapes()
    ws = [w for w in spec.report.warnings if w.kind == "primvar:normals"]
    assert len(ws) == 1 and ws[0].prim == "/tile" and "elementSize 24" in ws[0].message
    assert mesh.normals is not None
    assert np.allclose(np.unique(np.round(mesh.normals.astype(np.float64), 5), axis=0), [[0, 0, 1], [0, 0.6, 0.8]])
