"""Rendering on many machines with Dask's distributed scheduler (``whitted render --frames/--tiles
--scheduler/--workers/--resume``, ``whitted validate --scheduler/--workers``; docs/distributed.md).

:mod:`.frames` (frame ranges and file names), :mod:`.tiles` (a frame as row bands, assembled bit
for bit), :mod:`.tasks` (what a worker runs), :mod:`.cluster` (the client: a scheduler or a local
cluster), :mod:`.manifest` (the JSON record of finished frames), :mod:`.job` (submitting and
following a render's tasks) and :mod:`.command` (the command line's side). Nothing here imports
Dask until a distributed command runs.
"""
