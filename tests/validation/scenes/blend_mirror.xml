<?xml version="1.0"?>
<!-- A sphere that blends a diffuse BSDF and a perfect mirror half and half: whitted must
     trace the mirror lobe with weight 0.5. Used by tests/validation/test_validate_scene.py. -->
<scene version="3.0.0">
    <integrator type="whitted">
        <integer name="max_depth" value="6"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0, 2, -5" target="0, 0.6, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent"/>
        <film type="hdrfilm">
            <integer name="width" value="32"/>
            <integer name="height" value="24"/>
            <rfilter type="box"/>
        </film>
    </sensor>
    <shape type="rectangle">
        <transform name="to_world">
            <scale value="6"/>
            <rotate x="1" angle="-90"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.6, 0.6, 0.55"/>
        </bsdf>
    </shape>
    <shape type="sphere">
        <point name="center" x="0" y="0.9" z="0"/>
        <float name="radius" value="0.9"/>
        <bsdf type="blendbsdf">
            <float name="weight" value="0.5"/>
            <bsdf type="diffuse"><rgb name="reflectance" value="0.2, 0.4, 0.8"/></bsdf>
            <bsdf type="conductor"/>
        </bsdf>
    </shape>
    <shape type="sphere">
        <point name="center" x="1.6" y="0.4" z="-1.2"/>
        <float name="radius" value="0.4"/>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.8, 0.3, 0.2"/>
        </bsdf>
    </shape>
    <emitter type="point">
        <point name="position" x="1.5" y="4" z="-2"/>
        <rgb name="intensity" value="20, 20, 20"/>
    </emitter>
    <emitter type="constant">
        <rgb name="radiance" value="0.3, 0.35, 0.45"/>
    </emitter>
</scene>
