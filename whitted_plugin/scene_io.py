"""Loading a scene file for rendering, with command-line overrides applied.

Mitsuba XML is edited before Mitsuba parses it: the integrator becomes ``whitted`` (keeping the
scene's own ``whitted`` settings unless overridden) and the film takes the requested resolution.
USD files go through :mod:`whitted_plugin.usd` when it is available.
"""

from __future__ import annotations

import contextlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import mitsuba as mi

from .errors import SceneError
from .registry import INTEGRATOR_NAME

XML_SUFFIXES = (".xml",)
USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")


@dataclass
class LoadOptions:
    """What the command line asks to change in the scene."""

    integrator: dict = field(default_factory=dict)  # whitted parameters to set
    resolution: tuple[int, int] | None = None
    camera: str | None = None
    frame: float | None = None
    notes: list[str] = field(default_factory=list)  # things worth telling the user


def _xml_value(name: str, value) -> ET.Element:
    if isinstance(value, bool):
        return ET.Element("boolean", name=name, value=str(value).lower())
    if isinstance(value, int):
        return ET.Element("integer", name=name, value=str(value))
    if isinstance(value, float):
        return ET.Element("float", name=name, value=repr(value))
    if isinstance(value, (list, tuple)):
        return ET.Element("rgb", name=name, value=", ".join(repr(float(v)) for v in value))
    return ET.Element("string", name=name, value=str(value))


def _edit_xml(path: Path, options: LoadOptions, xml_edit=None) -> str:
    try:
        tree = ET.parse(path)
    except ET.ParseError as e:
        raise SceneError(f"'{path}' is not valid XML: {e}") from None
    root = tree.getroot()
    if root.tag != "scene":
        raise SceneError(f"'{path}' is not a Mitsuba scene (root element <{root.tag}>, expected <scene>)")
    for sensor in root.findall("sensor"):
        if sensor.get("type") == "irradiancemeter":
            # Mitsuba 3.9 loads it and then crashes the process in any integrator (its shape is null).
            raise SceneError(f"'{path}': an irradiancemeter must be nested in the <shape> whose irradiance it "
                             "measures, not placed at the top of the scene")
    integ = root.find("integrator")
    if integ is None or integ.get("type") != INTEGRATOR_NAME:
        if integ is not None:
            options.notes.append(f"the scene's '{integ.get('type')}' integrator is replaced by '{INTEGRATOR_NAME}'")
            root.remove(integ)
        integ = ET.Element("integrator", type=INTEGRATOR_NAME)
        root.insert(0, integ)
    for name, value in options.integrator.items():
        for old in [c for c in integ if c.get("name") == name]:
            integ.remove(old)
        integ.append(_xml_value(name, value))
    if options.resolution is not None:
        film = root.find("sensor/film")
        if film is None:
            raise SceneError(f"'{path}' has no <sensor> with a <film> to set the resolution on")
        for name, value in zip(("width", "height"), options.resolution, strict=True):
            for old in [c for c in film if c.get("name") == name]:
                film.remove(old)
            film.append(_xml_value(name, int(value)))
    if options.camera is not None:
        raise SceneError("--camera applies to USD scenes; a Mitsuba XML scene renders its first sensor")
    if xml_edit is not None:
        xml_edit(root)
    return ET.tostring(root, encoding="unicode")


def load_scene(path: str | Path, options: LoadOptions | None = None, xml_edit=None) -> mi.Scene:
    """Load a Mitsuba XML or USD scene with the overrides of ``options`` applied.

    ``xml_edit(root)``, for XML scenes, may change the parsed ``<scene>`` element further before
    Mitsuba reads it (the file itself is never written)."""
    path = Path(path)
    options = options or LoadOptions()
    if not path.exists():
        raise SceneError(f"cannot read scene '{path}': no such file")
    if not path.is_file():
        raise SceneError(f"cannot read scene '{path}': not a file")
    suffix = path.suffix.lower()
    if suffix in USD_SUFFIXES:
        return _load_usd(path, options)
    if suffix not in XML_SUFFIXES:
        raise SceneError(f"cannot read scene '{path}': unknown scene type '{suffix}' "
                         f"(use {', '.join(XML_SUFFIXES + USD_SUFFIXES)})")
    text = _edit_xml(path, options, xml_edit)
    with scene_folder_on_resolver(path.resolve().parent):
        try:
            return mi.load_string(text)
        except RuntimeError as e:
            raise SceneError(f"cannot load '{path}': {_first_line(e)}") from None


@contextlib.contextmanager
def scene_folder_on_resolver(folder: str | Path):
    """Put ``folder`` first on Mitsuba's file resolver while the block runs, then restore the resolver.

    The resolver is global: a folder left on it would let a later scene resolve a file that is
    missing beside it from an earlier scene's folder. Afterwards it holds exactly the paths it held
    before, in the same order (the same object, edited in place, so references to it stay valid).
    """
    resolver = mi.file_resolver()
    saved = list(resolver)
    resolver.prepend(str(folder))
    try:
        yield resolver
    finally:
        resolver.clear()
        for entry in saved:
            resolver.append(entry)


def _load_usd(path: Path, options: LoadOptions) -> mi.Scene:
    try:
        from . import usd
    except ImportError as e:
        raise SceneError(f"cannot read '{path}': USD support is not available ({e})") from None
    integrator = {"type": INTEGRATOR_NAME, **options.integrator}
    return usd.load_scene(path, frame=options.frame, camera=options.camera,
                          resolution=options.resolution, integrator=integrator)


def _first_line(e: Exception) -> str:
    text = str(e).strip()
    return text.splitlines()[-1] if text else type(e).__name__
