"""Per-prim ray visibility and holdout: read from ``whitted:``, RenderMan and Arnold attributes, inherited
down the namespace, passed to the integrator by shape id and listed by ``whitted info``."""

from __future__ import annotations

import mitsuba as mi
import numpy as np

import whitted_plugin  # noqa: F401  (sets the variant)
from whitted_plugin import usd
from whitted_plugin.cli.info import info_text
from whitted_plugin.usd import build

SPHERE = '''def Sphere "{name}"
        {{
            double radius = 0.5
            double3 xformOp:translate = ({x}, 0.5, 0)
            uniform token[] xformOpOrder = ["xformOp:translate"]
            {attrs}
        }}'''

STAGE = f'''def Xform "root"
{{
    bool whitted:visibility:shadow = false
    {SPHERE.format(name="plain", x=-3, attrs="")}
    {SPHERE.format(name="shows_shadow", x=-1.5, attrs="bool whitted:visibility:shadow = true")}
    def Xform "group"
    {{
        int primvars:ri:attributes:visibility:indirect = 0
        int primvars:ri:attributes:visibility:camera = 0
        {SPHERE.format(name="ours_win", x=0, attrs="bool whitted:visibility:camera = true")}
        {SPHERE.format(name="arnold", x=1.5, attrs="bool primvars:arnold:matte = true")}
    }}
    def Xform "instances"
    {{
        bool whitted:holdout = true
        def Xform "a" (instanceable = true
            references = </proto>)
        {{
        }}
    }}
}}
class Xform "proto"
{{
    {SPHERE.format(name="s", x=3, attrs="")}
}}
def Mesh "floor"
{{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-5, 0, -5), (-5, 0, 5), (5, 0, 5), (5, 0, -5)]
    uniform token subdivisionScheme = "none"
}}
def SphereLight "light"
{{
    float inputs:intensity = 100
    float inputs:radius = 0.1
    double3 xformOp:translate = (1, 5, 2)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
'''


def test_flags_are_inherited_overridden_below_and_ours_win_over_other_renderers(write_usda):
    spec = usd.read(write_usda("vis.usda", STAGE))
    by_prim = {item.prim: spec.visibility.get(item.name, frozenset()) for item in spec.items if hasattr(item, "prim")}
    assert by_prim["/root/plain"] == {"hide_shadow"}  # inherited from /root
    assert by_prim["/root/shows_shadow"] == set()  # its own true overrides the parent's false
    # RenderMan's indirect hides reflected and refracted rays; our camera = true beats its camera = 0.
    assert by_prim["/root/group/ours_win"] == {"hide_shadow", "hide_reflection", "hide_transmission"}
    assert by_prim["/root/group/arnold"] == {"hide_shadow", "hide_reflection", "hide_transmission", "hide_camera",
                                             "holdout"}
    assert by_prim["/root/instances/a"] == {"hide_shadow", "holdout"}  # an instance is flagged by its own id
    assert by_prim["/floor"] == set()
    text = info_text(spec)
    assert "visibility flags (4):" in text and "  /root/instances/a: hide_shadow, holdout" in text


def test_the_integrator_gets_the_flagged_ids_and_the_instance_stays_an_instance(write_usda):
    spec = usd.read(write_usda("vis.usda", STAGE))
    d = build.scene_dict(spec, integrator={"type": "whitted", "hide_camera": "floor"})
    integ = d["integrator"]
    assert integ["hide_camera"].split(",") == ["floor", "root_group_arnold"]  # the caller's own list is kept
    assert set(integ["hide_shadow"].split(",")) == {"root_plain", "root_group_ours_win", "root_group_arnold",
                                                    "root_instances_a"}
    assert integ["holdout"].split(",") == ["root_group_arnold", "root_instances_a"]
    assert d["root_instances_a"]["type"] == "instance"  # not flattened into a world mesh without its id
    d["sensor"]["film"].update(width=32, height=24)
    image = np.array(mi.render(mi.load_dict(d), spp=1))
    assert np.isfinite(image).all()


def test_a_point_instancers_flags_reach_every_instance_it_draws(write_usda):
    path = write_usda("pi.usda", '''def PointInstancer "scatter"
{
    bool whitted:visibility:camera = false
    rel prototypes = [</scatter/protos/ball>]
    int[] protoIndices = [0, 0, 0]
    point3f[] positions = [(0, 0, 0), (2, 0, 0), (4, 0, 0)]
    def Scope "protos"
    {
        def Sphere "ball"
        {
            double radius = 0.5
        }
    }
}
def SphereLight "light"
{
    float inputs:intensity = 100
}
''')
    spec = usd.read(path)
    d = build.scene_dict(spec)
    names = d["integrator"]["hide_camera"].split(",")
    assert len(names) == 3 and all(d[n]["type"] == "instance" for n in names)  # kept as instances, by id
