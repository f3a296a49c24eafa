"""A white diffuse plane under an orthographic camera looking straight down, for the light tests'
closed forms: the camera at y = 3 sees a 4 m x 4 m window centred on the origin of the plane y = 0."""

from __future__ import annotations

import numpy as np

HALF = 2.0  # half the window's side, metres

PLANE = """
def Camera "cam"
{
    token projection = "orthographic"
    float horizontalAperture = 40
    float verticalAperture = 40
    float2 clippingRange = (0.01, 100)
    double3 xformOp:translate = (0, 3, 0)
    float xformOp:rotateX = -90
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateX"]
}
def Mesh "plane" (prepend apiSchemas = ["MaterialBindingAPI"])
{
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(-3, 0, 3), (3, 0, 3), (3, 0, -3), (-3, 0, -3)]
    uniform token subdivisionScheme = "none"
    rel material:binding = </white>
}
def Material "white"
{
    token outputs:surface.connect = </white/s.outputs:surface>
    color3f whitted:specular = (0, 0, 0)
    color3f whitted:reflectivity = (0, 0, 0)
    def Shader "s"
    {
        uniform token info:id = "UsdPreviewSurface"
        color3f inputs:diffuseColor = (1, 1, 1)
        float inputs:roughness = 1
        token outputs:surface
    }
}
"""


def plane_points(n: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """World (x, z) of k x k points in each of n x n pixels, shape (n, n, k*k): image right +X, up -Z
    (the cell centres grid antialiasing samples, or points to average a closed form over)."""
    c = -HALF + (np.arange(n * k) + 0.5) / (n * k) * 2 * HALF
    x, z = np.meshgrid(c, c)

    def blocks(a):
        return a.reshape(n, k, n, k).transpose(0, 2, 1, 3).reshape(n, n, k * k)

    return blocks(x), blocks(z)
