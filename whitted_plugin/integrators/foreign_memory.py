"""Mesh buffers in memory that Dr.Jit did not allocate, which a recorded step cannot take as inputs.

On the LLVM backend an array made from a NumPy array (``mi.Float(numpy_array)``) maps the NumPy
memory instead of copying it. A recording (``dr.freeze``) that reads such an array inside a virtual
call (a mesh's vertices, read by ``compute_surface_interaction`` through the shapes' call) does not
take it as an input: the call's data holds the array's address, which Dr.Jit 1.5 records as a
literal when it is not one of its own allocations. A replay then reads that address whatever the
mesh holds now, and once the NumPy array is freed, whatever the allocator put there: a user who sets
``params["mesh.vertex_positions"] = mi.Float(numpy_array)`` before each frame got every other
replayed frame with stale vertices, silently.

Two defences:

* :func:`owned` copies an array into Dr.Jit's memory (what this package's own updates use: the
  time strata, the USD reader's meshes);
* :class:`ForeignKey` names the addresses of the scene's mesh buffers in mapped memory, and the
  recorded steps are keyed by it (:meth:`.wavefront.Wavefront.frozen_state`): a mapped buffer at a
  new address records anew, so a replay only ever reads the address it was recorded with, which then
  holds the mesh's current buffer. Buffers in Dr.Jit's memory (loaded by Mitsuba, computed by an
  optimiser's update, made by :func:`owned`) key nothing and replay as before.
"""

from __future__ import annotations

import hashlib

import drjit as dr
import mitsuba as mi
import numpy as np


def address(array) -> int:
    """The address of an evaluated flat JIT array's memory (0 for an empty one)."""
    if dr.width(array) == 0:
        return 0
    return np.frombuffer(array.memview(), dtype=np.uint8).ctypes.data


def owned(array):
    """A copy of the flat JIT ``array`` in memory that Dr.Jit allocated (see the module docstring);
    gradients flow through it."""
    out = dr.empty(type(array), dr.width(array))
    dr.scatter(out, array, dr.arange(mi.UInt32, dr.width(array)))
    dr.eval(out)
    return out


def _buffers(mesh: mi.Mesh):
    return (mesh.vertex_positions_buffer(), mesh.faces_buffer(), mesh.vertex_normals_buffer(),
            mesh.vertex_texcoords_buffer())


def _mapped(indices: set[int]) -> set[int]:
    """Which of these JIT variables hold mapped memory (Dr.Jit's variable list says so; it has no
    query of its own for one variable)."""
    mapped = set()
    for line in dr.whos(as_string=True).splitlines():
        fields = line.split(None, 1)
        if len(fields) == 2 and fields[0].isdigit() and int(fields[0]) in indices and "mapped mem" in fields[1]:
            mapped.add(int(fields[0]))
    return mapped


class ForeignKey:
    """:meth:`of` a scene's shapes: a digest of the addresses of their mesh buffers in mapped memory
    ("" where there is none), for the recordings' key.

    Each buffer is looked at once: the buffers seen at the last call are held, so that their JIT
    variable indices (which Dr.Jit reuses after a release) still name the same arrays, and only new
    ones are looked up in Dr.Jit's variable list."""

    def __init__(self):
        self._seen: dict[int, tuple[int, object]] = {}  # JIT index -> (address if mapped else 0, the array)

    def of(self, shapes) -> str:
        buffers = {}
        for shape in shapes:
            if shape.is_mesh():
                for buffer in _buffers(shape):
                    if buffer.index:
                        buffers[buffer.index] = buffer
        new = {index for index in buffers if index not in self._seen}
        mapped = _mapped(new) if new else set()
        seen = {}
        for index, buffer in buffers.items():
            if index in self._seen:
                seen[index] = self._seen[index]
            else:
                seen[index] = (address(buffer) if index in mapped else 0, buffer)
        self._seen = seen
        foreign = sorted(where for where, _ in seen.values() if where)
        return hashlib.blake2b(np.array(foreign, np.uint64).tobytes(), digest_size=8).hexdigest() if foreign else ""
