"""The stage: opening it, its units and up axis, the time to read, transforms in metres.

The reader keeps the stage's axes (Mitsuba has no preferred up direction) and scales every
position by ``metersPerUnit``, so a scene authored in centimetres and Z-up renders the same image,
light falloff included, as the same scene in metres and Y-up. The up axis matters only where a
convention depends on it: the default camera and a ``DomeLight_1`` whose ``poleAxis`` is "scene".

The time read (:func:`default_time`) is the ``--frame`` asked for, else the stage's
``startTimeCode`` when its root layer authors a time range, else the earliest time sample of any
attribute of the stage (cameras, transforms, points and the rest), else the default time. usdview
reads a stage without a range at time 0, which shows the same thing whenever no sample lies before
0 (USD holds the first sample's value before it); files whose samples start at 1 or 1001 (Maya and
Solaris exports) thus read their first frame, not the default values they also carry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom

from .diagnostics import Report, UsdSceneError

RENDER_PURPOSES = (UsdGeom.Tokens.default_, UsdGeom.Tokens.render)


def open_stage(path: Path) -> Usd.Stage:
    """Open ``path`` with every payload loaded; a file that is not USD is a :class:`UsdSceneError`."""
    if Sdf.FileFormat.FindByExtension(path.suffix.lstrip(".").lower()) is None:
        raise UsdSceneError(path, "not a USD file (unknown extension)")
    try:
        stage = Usd.Stage.Open(str(path), Usd.Stage.LoadAll)
    except Tf.ErrorException as e:
        raise UsdSceneError(path, f"not a readable USD file: {_tf_message(e)}") from None
    if stage is None:
        raise UsdSceneError(path, "not a readable USD file")
    return stage


def _tf_message(e: Exception) -> str:
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    for ln in lines:  # pxr's messages start with "Error in '...' at line ...": keep the reason
        if "Failed" in ln or "syntax" in ln.lower() or "error" in ln.lower():
            return ln.split(" -- ")[-1][:300]
    return (lines[-1] if lines else type(e).__name__)[:300]


@dataclass
class Context:
    """Everything a translator needs besides the prim: the stage, units, time and the report."""

    path: Path
    stage: Usd.Stage
    time: Usd.TimeCode
    meters_per_unit: float
    up_axis: str  # "Y" or "Z"
    report: Report
    xforms: UsdGeom.XformCache = field(init=False)

    def __post_init__(self):
        self.xforms = UsdGeom.XformCache(self.time)

    @property
    def units(self) -> np.ndarray:
        """Scene units to metres, as a 4x4 column-vector matrix."""
        return np.diag([self.meters_per_unit] * 3 + [1.0])

    def world(self, prim: Usd.Prim) -> np.ndarray:
        """Local-to-world of ``prim`` in metres, 4x4, for column vectors."""
        return self.units @ gf_to_np(self.xforms.GetLocalToWorldTransform(prim))

    def relative(self, prim: Usd.Prim, root: Usd.Prim) -> np.ndarray:
        """Transform of ``prim`` relative to ``root`` (scene units: the instance carries the units)."""
        m = gf_to_np(self.xforms.GetLocalToWorldTransform(prim))
        r = gf_to_np(self.xforms.GetLocalToWorldTransform(root))
        return np.linalg.solve(r, m)

    def warn(self, kind: str, prim, message: str) -> None:
        self.report.warn(kind, getattr(prim, "GetPath", lambda: prim)(), message)

    def error(self, message: str, prim=None) -> UsdSceneError:
        return UsdSceneError(self.path, message, str(prim.GetPath()) if prim is not None else None)


def gf_to_np(m) -> np.ndarray:
    """A Gf matrix (row-major, row vectors) as a numpy matrix for column vectors."""
    return np.array(m, dtype=np.float64).reshape(4, 4).T


def make_context(path: Path, stage: Usd.Stage, frame: float | None, report: Report) -> Context:
    layer = stage.GetRootLayer()
    mpu = layer.pseudoRoot.GetInfo("metersPerUnit") if layer.pseudoRoot.HasInfo("metersPerUnit") else None
    if mpu is None:
        mpu = 0.01  # the UsdGeom fallback
    mpu = float(mpu)
    if not np.isfinite(mpu) or mpu <= 0:
        report.warn("stage", "/", f"metersPerUnit = {mpu} is not a positive number; using 0.01")
        mpu = 0.01
    up = str(layer.pseudoRoot.GetInfo("upAxis")) if layer.pseudoRoot.HasInfo("upAxis") else "Y"
    if up not in ("Y", "Z"):
        report.warn("stage", "/", f"upAxis {up!r} is not 'Y' or 'Z'; treated as 'Y'")
        up = "Y"
    time = Usd.TimeCode(float(frame)) if frame is not None else default_time(stage)
    for err in _composition_errors(stage):
        report.warn("composition", err[0], err[1])
    return Context(path, stage, time, mpu, up, report)


SAMPLED = (Usd.ResolveInfoSourceTimeSamples, Usd.ResolveInfoSourceValueClips, Usd.ResolveInfoSourceSpline)


def default_time(stage: Usd.Stage) -> Usd.TimeCode:
    """The time to read when none is asked for: the authored start time code, else the earliest
    time sample (:func:`earliest_time_sample`), else the default time."""
    if stage.HasAuthoredTimeCodeRange():
        return Usd.TimeCode(stage.GetStartTimeCode())
    first = earliest_time_sample(stage)
    return Usd.TimeCode.Default() if first is None else Usd.TimeCode(first)


def earliest_time_sample(stage: Usd.Stage) -> float | None:
    """The earliest time sample of any attribute on the stage's prims and its instance prototypes
    (each prototype once, however many instances share it), or ``None`` when nothing is sampled."""
    first = None
    prims = (p for root in [stage.GetPseudoRoot(), *stage.GetPrototypes()] for p in Usd.PrimRange(root))
    for prim in prims:
        for attr in prim.GetAuthoredAttributes():  # only authored opinions can be time samples
            if attr.GetResolveInfo().GetSource() not in SAMPLED:
                continue
            bracket = attr.GetBracketingTimeSamples(-math.inf)
            if bracket and (first is None or bracket[0] < first):
                first = float(bracket[0])
    return first


def _composition_errors(stage: Usd.Stage) -> list[tuple[str, str]]:
    """Broken references, payloads and sublayers, as (prim, message)."""
    out = []
    get = getattr(stage, "GetCompositionErrors", None)
    if get is not None:
        for e in get():
            text = " ".join(e.split()) if isinstance(e, str) else " ".join(str(e).split())
            out.append((_prim_in(text), f"composition error: {text[:300]}"))
    return out


def _prim_in(text: str) -> str:
    import re

    m = re.search(r"<(/[^>]*)>", text)
    return m.group(1) if m else "/"


def is_rendered(ctx: Context, prim: Usd.Prim) -> bool:
    """Not invisible, and of render or default purpose (both inherit, so callers prune below)."""
    img = UsdGeom.Imageable(prim)
    if not img:
        return True
    vis = img.GetVisibilityAttr().Get(ctx.time)
    if vis == UsdGeom.Tokens.invisible:
        return False
    purpose = img.GetPurposeAttr().Get()
    return purpose in RENDER_PURPOSES or purpose is None


def uniform_scale(m: np.ndarray) -> tuple[float, bool]:
    """The cube root of |det| of the linear part, and whether the linear part is a similarity."""
    a = m[:3, :3]
    det = float(np.linalg.det(a))
    s = abs(det) ** (1.0 / 3.0)
    if s == 0 or not np.isfinite(s):
        return 0.0, False
    q = a / s
    return s, bool(np.allclose(q.T @ q, np.eye(3), atol=1e-4))


def rigid(m: np.ndarray) -> np.ndarray:
    """``m`` with scale and shear removed (Gram-Schmidt on the X and Y axes, Z their cross product)."""
    x = m[:3, 0] / np.linalg.norm(m[:3, 0])
    y = m[:3, 1] - x * np.dot(x, m[:3, 1])
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    if np.dot(z, m[:3, 2]) < 0:  # a mirrored frame: keep the authored Z (the look direction)
        z = -z
    out = np.eye(4)
    out[:3, 0], out[:3, 1], out[:3, 2], out[:3, 3] = x, y, z, m[:3, 3]
    return out
