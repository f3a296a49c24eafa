"""``whitted bench``: the renderer's speed against the limit of the machine it runs on.

One module per measured item of the benchmark (issue 4):

1. :mod:`.limit`: ``scene.ray_intersect`` / ``scene.ray_test`` throughput, the ceiling;
2. :mod:`.throughput`: ``whitted`` on the classic scene, rays per second and the ratio to the ceiling;
3. :mod:`.vs_path`: equal-time error against Mitsuba's ``path`` on a Whitted-equivalent scene;
4. :mod:`.scaling` (with :mod:`.meshes` and :mod:`.worker`): time against resolution, triangle
   count and max_depth, compile time, cold and warm first-render latency;
5. :mod:`.adaptive`: adaptive supersampling against a 4x4 grid;
6. :mod:`.memory`: peak resident memory of a large render.

:mod:`.lens_time` (full mode only): depth of field and motion blur against ``path`` at equal time, and
the cost of a time stratum.

:mod:`.runner` runs them all, :mod:`.report` prints the table and judges the targets,
:mod:`.plots` draws items 4 and 5.
"""
