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
* :class:`ForeignKey` names the addresses of the scene's mesh buffers that :func:`owned` did not
  make, and the recorded steps are keyed by it (:meth:`.wavefront.Wavefront.frozen_state`): a buffer
  at a new address records anew, so a replay only ever reads the address it was recorded with, which
  then holds the mesh's current buffer. Buffers computed by Dr.Jit (an optimiser's update) are keyed
  too (they cannot be told apart from mapped ones): each new one records its steps anew, as a traced
  step would cost, and the image stays right.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict

import drjit as dr
import mitsuba as mi
import numpy as np

# (JIT variable index, address) of the arrays owned() made, the most recent ones; a variable index
# and an address are both reused after a release, so an entry counts only while both match.
_OWNED: OrderedDict[tuple[int, int], None] = OrderedDict()
_OWNED_KEPT = 1 << 16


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
    _OWNED[(out.index, address(out))] = None
    while len(_OWNED) > _OWNED_KEPT:
        _OWNED.popitem(last=False)
    return out


def _buffers(mesh: mi.Mesh):
    return (mesh.vertex_positions_buffer(), mesh.faces_buffer(), mesh.vertex_normals_buffer(),
            mesh.vertex_texcoords_buffer())


class ForeignKey:
    """:meth:`of` a scene's shapes: a digest of the addresses of their mesh buffers that :func:`owned`
    did not make ("" where there is none), for the recordings' key.

    An address is looked up once per buffer: the buffers seen at the last call are held, so that
    their JIT variable indices (which Dr.Jit reuses after a release) still name the same arrays
    (a memory view costs microseconds, a thousand meshes' buffers milliseconds)."""

    def __init__(self):
        self._seen: dict[int, tuple[int, object]] = {}  # JIT index -> (address, 0 if owned; the array)

    def of(self, shapes) -> str:
        seen, foreign = {}, []
        for shape in shapes:
            if not shape.is_mesh():
                continue
            for buffer in _buffers(shape):
                index = buffer.index
                if index in seen:
                    where = seen[index][0]
                elif index in self._seen:
                    where = self._seen[index][0]
                else:
                    where = address(buffer)
                    if (index, where) in _OWNED:
                        where = 0
                seen[index] = (where, buffer)
                if where:
                    foreign.append(where)
        self._seen = seen
        return hashlib.blake2b(np.array(foreign, np.uint64).tobytes(), digest_size=8).hexdigest() if foreign else ""
