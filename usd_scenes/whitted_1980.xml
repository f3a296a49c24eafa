<?xml version="1.0" encoding="utf-8"?>
<!-- Whitted's 1980 picture: a glass sphere in front of a mirror sphere, over a red and yellow
     checkerboard, under a blue sky and one point light, in the seed's classic shading. -->
<scene version="3.0.0">
    <integrator type="whitted">
        <integer name="max_depth" value="8"/>
        <string name="shading" value="classic"/>
        <rgb name="ambient" value="0.12, 0.12, 0.14"/>
        <string name="shadows" value="transmissive"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="38"/>
        <transform name="to_world">
            <lookat origin="0, 1.7, -5.5" target="-0.25, 0.95, 2" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="4"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="512"/>
            <integer name="height" value="512"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <!-- Sky: the colour of escaping rays (classic shading lights nothing with it). -->
    <emitter type="constant">
        <rgb name="radiance" value="0.25, 0.45, 0.95"/>
    </emitter>

    <emitter type="point">
        <point name="position" x="3" y="7" z="-3"/>
        <rgb name="intensity" value="75, 75, 75"/>
    </emitter>

    <shape type="rectangle">
        <transform name="to_world">
            <scale value="5"/>
            <rotate x="1" angle="-90"/>
            <translate z="3"/>
        </transform>
        <bsdf type="whitted_bsdf">
            <texture type="checkerboard" name="diffuse_reflectance">
                <rgb name="color0" value="0.85, 0.08, 0.05"/>
                <rgb name="color1" value="0.95, 0.85, 0.1"/>
                <transform name="to_uv">
                    <scale value="10"/>
                </transform>
            </texture>
            <rgb name="specular_reflectance" value="0, 0, 0"/>
        </bsdf>
    </shape>

    <!-- The mirror sphere, behind. -->
    <shape type="sphere">
        <point name="center" x="-1.1" y="1.25" z="3.2"/>
        <float name="radius" value="1.25"/>
        <bsdf type="whitted_bsdf">
            <rgb name="diffuse_reflectance" value="0.08, 0.08, 0.1"/>
            <rgb name="specular_reflectance" value="0.8, 0.8, 0.8"/>
            <float name="exponent" value="120"/>
            <rgb name="reflectivity" value="0.85, 0.85, 0.85"/>
        </bsdf>
    </shape>

    <!-- The glass sphere, in front: Fresnel-weighted reflection and refraction. -->
    <shape type="sphere">
        <point name="center" x="0.55" y="0.95" z="0.6"/>
        <float name="radius" value="0.95"/>
        <bsdf type="whitted_bsdf">
            <rgb name="diffuse_reflectance" value="0.0, 0.0, 0.0"/>
            <rgb name="specular_reflectance" value="0.9, 0.9, 0.9"/>
            <float name="exponent" value="300"/>
            <rgb name="reflectivity" value="1, 1, 1"/>
            <rgb name="transmittance" value="0.95, 0.95, 0.95"/>
            <float name="eta" value="1.5"/>
            <boolean name="fresnel" value="true"/>
        </bsdf>
    </shape>
</scene>
