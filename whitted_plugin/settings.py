"""Every setting of the ``whitted`` integrator, described once.

Each :class:`Setting` says its name, type, default, range and meaning, and whether it is a
command-line flag, a USD attribute (``whitted:NAME``) and a Blender property. Everything else is
derived from :data:`SETTINGS`: parsing Mitsuba properties (:func:`parse_properties`, which refuses an
unknown name or an out-of-range value by name), the ``whitted render`` options
(:func:`add_arguments`), reading and writing USD (:func:`from_usd`, :func:`usd_type`), the Blender
property group (the add-on reads :data:`SETTINGS`), and the parameter tables of the plugin docstring
(:func:`rst_table`) and of the README (:func:`markdown_table`; a test checks that the README holds
the generated one; ``python scripts/update_readme.py`` rewrites it).

This module needs neither Mitsuba nor a variant.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

# The kinds of value a setting holds, and how each appears in Mitsuba, USD and the tables.
KINDS = ("int", "float", "bool", "choice", "rgb", "list")
_MITSUBA_TYPE = {"int": "|int|", "float": "|float|", "bool": "|bool|", "choice": "|string|", "rgb": "|spectrum|",
                 "list": "|string|"}
_README_TYPE = {"int": "int", "float": "float", "bool": "bool", "choice": "string", "rgb": "rgb", "list": "string"}
_USD_TYPE = {"int": "int", "float": "float", "bool": "bool", "choice": "string", "rgb": "color3f", "list": "string"}


class SettingError(ValueError):
    """A setting's name or value is not accepted; the message names the setting."""


@dataclass(frozen=True)
class Setting:
    """One integrator setting.

    ``doc`` is one sentence (the CLI help, the Blender tooltip and the start of the tables' text);
    ``details`` adds what the tables say beyond it. ``minimum`` is inclusive unless ``above`` is
    set (then the value must be greater). ``cli``: the flag (``None``: no flag); ``parse_text``:
    how the flag's text becomes a value, where plain ``int``/``float`` parsing is not enough.
    ``blender``: the property's label in the add-on (``None``: the add-on derives the value from
    its own settings, e.g. the antialiasing mode).
    """

    name: str
    kind: str
    default: Any
    doc: str
    details: str = ""
    choices: tuple[str, ...] = ()
    choice_docs: tuple[str, ...] = ()  # one line per choice (the Blender menu's tooltips)
    minimum: float | None = None
    above: bool = False
    maximum: float | None = None
    cli: str | None = None
    metavar: str | None = None
    parse_text: Callable[[str], Any] | None = None
    blender: str | None = None
    blender_subtype: str = "NONE"
    soft_max: float | None = None
    usd: bool = True
    item: str = "name"  # what one entry of a list setting is called in messages
    also: tuple = ()  # values accepted outside the range, with a meaning of their own (max_depth -1)
    blender_from: str = ""  # where the add-on derives the value from, when it has no property of its own

    @property
    def usd_name(self) -> str:
        return f"whitted:{self.name}"

    # --- values ---------------------------------------------------------------------------------

    def coerce(self, value: Any) -> Any:
        """``value`` as this setting's Python type (int, float, bool, str, an RGB tuple or a tuple of
        names), checked against the choices and the range; :class:`SettingError` names the setting."""
        try:
            v = _COERCE[self.kind](self, value)
        except (TypeError, ValueError) as e:
            got = "" if self.kind == "list" else f", got {value!r}"
            raise SettingError(f"'{self.name}' {e}{got}") from None
        self.check(v)
        return v

    def check(self, v: Any) -> None:
        values = v if self.kind == "rgb" else (v,) if self.kind in ("int", "float") else ()
        for x in values:
            if x in self.also:
                continue
            if self.minimum is not None and (x <= self.minimum if self.above else x < self.minimum):
                raise SettingError(f"'{self.name}' must be {'>' if self.above else '>='} {_num(self.minimum)}"
                                   f"{''.join(f' or {_num(a)}' for a in self.also)}, got {_show(v)}")
            if self.maximum is not None and x > self.maximum:
                raise SettingError(f"'{self.name}' must be <= {_num(self.maximum)}, got {_show(v)}")

    def to_mitsuba(self, v: Any) -> Any:
        """A coerced value as it goes into a Mitsuba scene dictionary."""
        if self.kind == "rgb":
            return {"type": "rgb", "value": list(v)}
        if self.kind == "list":
            return ",".join(v)
        return v

    def to_text(self, v: Any) -> str:
        """A coerced value as the tables and ``--help`` show it."""
        if self.kind == "rgb":
            return _num(v[0]) if len(set(v)) == 1 else ", ".join(_num(c) for c in v)
        if self.kind == "list":
            return ",".join(v) if v else '""'
        if self.kind == "bool":
            return "true" if v else "false"
        return _num(v) if self.kind in ("int", "float") else str(v)

    def range_text(self) -> str:
        if self.choices:
            return " | ".join(self.choices)
        parts = []
        if self.minimum is not None:
            parts.append(f"{'>' if self.above else '>='} {_num(self.minimum)}")
        if self.maximum is not None:
            parts.append(f"<= {_num(self.maximum)}")
        return ", ".join(parts) + "".join(f", or {_num(a)}" for a in self.also)


def _num(x) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def _show(v) -> str:
    return ", ".join(_num(c) for c in v) if isinstance(v, tuple) else _num(v)


def _as_int(s: Setting, value) -> int:
    if isinstance(value, bool):
        raise TypeError("must be an integer")
    if isinstance(value, str):
        value = value.strip()
        try:
            return int(value)
        except ValueError:
            raise ValueError("must be an integer") from None
    f = float(value)
    if f != int(f):
        raise ValueError("must be an integer")
    return int(f)


def _as_float(s: Setting, value) -> float:
    if isinstance(value, bool):
        raise TypeError("must be a number")
    if isinstance(value, str) and s.parse_text is not None:
        return float(s.parse_text(value))
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError("must be a number") from None
    if v != v:
        raise ValueError("must be a number")
    return v


def _as_bool(s: Setting, value) -> bool:
    if isinstance(value, str):
        t = value.strip().lower()
        if t in ("true", "1", "yes", "on"):
            return True
        if t in ("false", "0", "no", "off"):
            return False
        raise ValueError("must be true or false")
    if isinstance(value, (bool, int)) and value in (0, 1):
        return bool(value)
    raise TypeError("must be true or false")


def _as_choice(s: Setting, value) -> str:
    v = str(value).strip()
    if v not in s.choices:
        raise ValueError(f"must be one of {', '.join(s.choices)}")
    return v


def _as_rgb(s: Setting, value) -> tuple[float, float, float]:
    if isinstance(value, Mapping):  # {"type": "rgb", "value": ...}
        value = value.get("value")
    if isinstance(value, str):
        value = [float(c) for c in value.replace(",", " ").split()]
    if isinstance(value, bool):
        raise TypeError("must be a number or an RGB triple")
    if isinstance(value, (int, float)):
        value = [value]
    try:
        rgb = [float(c) for c in value]
    except (TypeError, ValueError):
        raise ValueError("must be a number or an RGB triple") from None
    if len(rgb) == 1:
        rgb *= 3
    if len(rgb) != 3 or any(c != c for c in rgb):
        raise ValueError("must be a number or an RGB triple")
    return tuple(rgb)


def _as_list(s: Setting, value) -> tuple[str, ...]:
    items = value.split(",") if isinstance(value, str) else list(value)
    names = [str(n).strip() for n in items if str(n).strip()]
    unknown = [n for n in names if n not in s.choices] if s.choices else []  # no choices: free names (shape ids)
    if unknown:
        noun = s.item + ("s" if len(unknown) > 1 else "")
        raise ValueError(f"has unknown {noun} {', '.join(map(repr, unknown))}; choose from {', '.join(s.choices)}")
    return tuple(dict.fromkeys(names))


_COERCE = {"int": _as_int, "float": _as_float, "bool": _as_bool, "choice": _as_choice, "rgb": _as_rgb,
           "list": _as_list}


def parse_size_mb(text: str) -> float:
    """``"512M"``, ``"2G"``, ``"1500"`` (megabytes) -> megabytes."""
    units = {"K": 1 / 1024, "M": 1.0, "G": 1024.0}
    t = text.strip().upper().removesuffix("B").removesuffix("I")
    scale = units.get(t[-1:])
    try:
        return float(t[:-1] if scale else t) * (scale or 1.0)
    except ValueError:
        raise ValueError("must be a size such as 512M or 2G") from None


# --- the settings ----------------------------------------------------------------------------------

SHADINGS = ("physical", "classic")
SHADOWS = ("opaque", "transmissive")
AA_MODES = ("sampler", "grid", "jitter", "adaptive")
SCHEDULES = ("auto", "wavefront", "loop")
AOVS = ("depth", "normal", "albedo", "rays", "position", "uv", "emission", "shape_index")

# Per-ray visibility (:mod:`whitted_plugin.integrators.visibility`): shape ids, as Cycles' object flags.
_PASSES = " A ray that meets such a shape continues through it unchanged."
VISIBILITY = (
    ("hide_camera", "Shapes (ids) the camera does not see; they still cast shadows and show in reflections.",
     "Eye rays, and the rays that continue them through cut-outs and hidden shapes." + _PASSES),
    ("hide_reflection", "Shapes (ids) that mirror and glossy reflection rays do not see (Cycles' Glossy).",
     "A reflected ray keeps this kind until its next bounce." + _PASSES),
    ("hide_transmission", "Shapes (ids) that refracted rays do not see (Cycles' Transmission).",
     "Refracted and glossy transmission rays; a pass-through (null lobe) ray keeps its parent's kind." + _PASSES),
    ("hide_shadow", "Shapes (ids) that cast no shadow: shadow rays pass through them.",
     "In both `shadows` modes."),
    ("holdout", "Shapes (ids) that are holes where the camera sees them: black, alpha 0 (Cycles' Holdout).",
     "Only rays of the camera's kind hold out (as in Cycles); reflected and refracted rays see the shape "
     "with its material, and it casts shadows."),
)

SETTINGS: tuple[Setting, ...] = (
    Setting("max_depth", "int", 8, "Longest chain of rays, the eye ray included (-1: unlimited).",
            "A chain shades up to `max_depth` hits and the last spawns nothing. This is Mitsuba's `path` "
            "with `max_depth + 1` (computing Whitted's transport) less one thing `path` adds: emitters "
            "seen along a mirror or refracted direction of the last hit. -1 traces until no ray is alive, "
            "at most 1024 rays deep (a closed mirror box would never end).",
            minimum=1, also=(-1,), cli="--max-depth", metavar="D", blender="Max Depth", soft_max=64),
    Setting("shading", "choice", "physical", "The illumination model.",
            "`physical`: the scene's BSDFs and emitters in their units; `classic`: the seed's model "
            "`c_r c_a + Σ S_i (c_r c_l max(0, n·l) + c_l c_p max(0, h·n)^p)` without 1/π (other BSDFs "
            "times π; environments only colour escaping rays).",
            choices=SHADINGS, cli="--shading", blender="Shading",
            choice_docs=("The scene's materials and lights in physical units, as Cycles renders them",
                         "Whitted's 1980 formula, without the 1/pi")),
    Setting("ambient", "rgb", (0.0, 0.0, 0.0), "Ambient colour c_a, added as c_r c_a at every hit.",
            minimum=0.0, cli="--ambient", metavar="A|R,G,B", blender="Ambient", blender_subtype="COLOR",
            soft_max=1.0),
    Setting("shadows", "choice", "opaque", "How shadow rays meet surfaces.",
            "`opaque`: any surface blocks them; `transmissive`: they pass through transmissive surfaces, "
            "attenuated per channel, without bending.",
            choices=SHADOWS, cli="--shadows", blender="Shadows",
            choice_docs=("Every surface blocks shadow rays (Whitted's, and Cycles' without caustics)",
                         "Shadow rays pass through glass, tinted by it")),
    Setting("area_samples", "int", 16, "Stratified shadow samples per area light or environment.",
            "Rounded up to a square (16 = 4 x 4).",
            minimum=1, cli="--area-samples", metavar="N", blender="Area Light Samples", soft_max=256),
    Setting("glossy_depth", "int", -1, "Hits, from the eye ray's, whose rough lobes spawn glossy rays (-1: automatic).",
            "The glossy and translucent lobes (rough metal, frosted glass, plastic's highlight) of the first "
            "`glossy_depth` hits of a chain send `glossy_samples` rays each, combined with the shadow rays by "
            "multiple importance sampling; deeper hits light them by shadow rays only, as Whitted's transport "
            "does. -1: 2 in `physical` shading, 0 (off, the seed's picture) in `classic`. The rays of a tree grow "
            "as `glossy_samples^glossy_depth`.",
            minimum=0, also=(-1,), cli="--glossy-depth", metavar="D", blender="Glossy Depth", soft_max=8),
    Setting("glossy_samples", "int", 4, "Glossy rays per hit of a rough lobe (stratified).",
            "Rounded up to a square (4 = 2 x 2), strata of the BSDF's 2D sample.",
            minimum=1, cli="--glossy-samples", metavar="N", blender="Glossy Samples", soft_max=64),
    Setting("hide_emitters", "bool", False, "Hide emitters (and the environment) seen directly by the camera.",
            cli="--hide-emitters", blender="Hide Emitters"),
    Setting("min_weight", "float", 0.0, "Adaptive tree depth: rays whose throughput is at most this are not traced.",
            "Hall and Greenberg's: mirror, refracted and pass-through rays with every channel of their "
            "throughput at most this are dropped; 0 traces every live branch down to `max_depth`.",
            minimum=0.0, cli="--min-weight", metavar="W", blender="Min Weight", soft_max=0.1),
    Setting("aovs", "list", (), "Extra channels after R, G, B (and A).",
            "Any of `depth` (camera-to-first-hit distance along the eye ray, 0 on a miss), `normal` "
            "(world-space shading normal), `albedo` (diffuse reflectance), `rays` (rays cast for the "
            "pixel, all samples and shadow rays included), `position` (world-space first hit), `uv` "
            "(the hit's u, v and 1; 0 on a miss), `emission` (radiance emitted by the surface seen), "
            "`shape_index` (1 + the place in the scene's shapes of the shape or instance seen, 0 on a miss).",
            choices=AOVS, cli="--aov", metavar="LIST", item="AOV", blender_from="the view layer's passes"),
    Setting("aa", "choice", "sampler", "Antialiasing: where the samples of a pixel go.",
            "`sampler`: the scene's sampler, `spp` samples, the film's filter; `grid`: `aa_grid`² samples "
            "at cell centres (`spp` ignored); `jitter`: the same cells, each sample placed randomly "
            "inside, `spp` such grids; `adaptive`: Whitted's, pixel corners and centres first, "
            "subdivision where they differ. Grid, jitter and adaptive are box filtered.",
            choices=AA_MODES, cli="--aa", blender_from="Antialiasing"),
    Setting("aa_grid", "int", 3, "Cells per side for the grid and jitter patterns.",
            "The seed's 3 x 3 and 4 x 4.", minimum=1, cli="--aa-grid", metavar="N",
            blender_from="Samples and Jitter Cells"),
    Setting("aa_threshold", "rgb", (0.25, 0.2, 0.4),
            "Adaptive: per-channel contrast (max − min)/(max + min) that triggers subdivision.",
            "Rayshade's values; a negative threshold refines every cell down to `aa_max_level`.",
            cli="--aa-threshold", metavar="T|R,G,B", blender="Threshold",
            soft_max=1.0),
    Setting("aa_max_level", "int", 3, "Adaptive: deepest subdivision (2^level x 2^level centres in a pixel).",
            minimum=0, maximum=12, cli="--aa-max-level", metavar="L", blender="Max Level"),
    Setting("memory_budget", "float", 1024.0, "Megabytes the wavefront may use; larger renders run in passes.",
            "Passes are whole rows; grid, jitter and adaptive give the same image bit for bit in any "
            "split, sampler mode seeds each pass anew (statistically the same image).",
            minimum=0.0, above=True, cli="--memory-budget", metavar="SIZE", parse_text=parse_size_mb,
            blender="Memory Budget", soft_max=16384.0),
    Setting("schedule", "choice", "auto", "How the ray tree is scheduled: depth by depth, or depth first in one loop.",
            "`wavefront`: one depth of every tree at a time over a compacted queue; `loop`: the eye rays "
            "and glossy depths as wavefront steps, the deeper rays walked depth first per lane in one "
            "symbolic loop (falls back to `wavefront`, said once, for holdouts, lights that sample eagerly, "
            "gradients or a tree too deep for its stack); `auto`: the loop wherever it can trace the scene "
            "(it measured faster on every scene tried), else the wavefront, quietly. The image is the same "
            "bit for bit.",
            choices=SCHEDULES, cli="--schedule", blender="Tree Schedule",
            choice_docs=("The loop where it can trace the scene, else the wavefront",
                         "One depth of every tree at a time", "Each lane walks its sample's tree depth first")),
    Setting("time_samples", "int", 8, "Motion blur: time strata of the shutter interval in a scene that moves.",
            "Each stratum is one state of the moving shapes (at its midpoint), traced with its share of "
            "every pixel's samples; 1 renders the mid-shutter state. A scene that does not move ignores it.",
            minimum=1, maximum=1024, cli="--time-samples", metavar="N", blender="Time Samples", soft_max=64),
    *(Setting(name, "list", (), doc, details, cli=f"--{name.replace('_', '-')}", metavar="IDS", item="shape id",
              usd=False, blender_from="the objects' Visibility panel") for name, doc, details in VISIBILITY),
)

BY_NAME: dict[str, Setting] = {s.name: s for s in SETTINGS}
DEFAULTS: dict[str, Any] = {s.name: s.default for s in SETTINGS}


# --- the parsed settings -----------------------------------------------------------------------------

_PY_TYPE = {"int": int, "float": float, "bool": bool, "choice": str, "rgb": tuple, "list": tuple}

Config = dataclasses.make_dataclass(
    "Config", [(s.name, _PY_TYPE[s.kind], dataclasses.field(default=s.default)) for s in SETTINGS], frozen=True,
    namespace={"__doc__": "The integrator's settings, parsed and checked (one attribute per :data:`SETTINGS`).",
               "__module__": __name__})


def make_config(values: Mapping[str, Any] | None = None, *, where: str = "whitted") -> Config:
    """A :class:`Config` from ``{name: value}``; unknown names and bad values raise :class:`SettingError`."""
    values = dict(values or {})
    unknown = sorted(set(values) - set(BY_NAME))
    if unknown:
        raise SettingError(f"{where}: unknown parameter{'s' if len(unknown) > 1 else ''} "
                           f"{', '.join(map(repr, unknown))}; the parameters are {', '.join(BY_NAME)}")
    try:
        return Config(**{name: BY_NAME[name].coerce(v) for name, v in values.items()})
    except SettingError as e:
        raise SettingError(f"{where}: {e}") from None


def parse_properties(props) -> Config:
    """The settings in a Mitsuba ``Properties`` (the plugin's constructor argument)."""
    values = {name: props.get(name) for name in list(props.keys())}
    for name in values:
        props.mark_queried(name)
    return make_config(values)


def to_mitsuba(values: Mapping[str, Any]) -> dict:
    """``{name: value}`` (coerced and checked) as entries of a ``whitted`` integrator dictionary."""
    config = make_config(values)
    return {name: BY_NAME[name].to_mitsuba(getattr(config, name)) for name in values}


def changed(config: Config) -> dict:
    """The settings of ``config`` that differ from their defaults."""
    return {s.name: getattr(config, s.name) for s in SETTINGS if getattr(config, s.name) != s.default}


# --- the command line -------------------------------------------------------------------------------


def add_arguments(parser) -> None:
    """One argparse option per setting with a flag; unset options stay ``None``."""
    import argparse

    for s in SETTINGS:
        if s.cli is None:
            continue

        def parse(text: str, s=s):
            try:
                return s.coerce(s.parse_text(text) if s.parse_text is not None else text)
            except (SettingError, ValueError) as e:
                raise argparse.ArgumentTypeError(str(e).removeprefix(f"'{s.name}' ")) from None

        extra = {"choices": s.choices} if s.kind == "choice" else {}
        if s.kind == "bool":
            parser.add_argument(s.cli, dest=s.name, action=argparse.BooleanOptionalAction, default=None,
                                help=f"{s.doc} (default: {s.to_text(s.default)})")
            continue
        parser.add_argument(s.cli, dest=s.name, type=(lambda t: t) if extra else parse, metavar=s.metavar,
                            default=None, help=f"{s.doc} (default: {s.to_text(s.default)})", **extra)


def from_args(args) -> dict:
    """The settings the command line set (``{name: value}``)."""
    return {s.name: getattr(args, s.name) for s in SETTINGS if s.cli and getattr(args, s.name, None) is not None}


# --- USD ---------------------------------------------------------------------------------------------


def usd_type(setting: Setting) -> str:
    """The Sdf value type name of a setting's ``whitted:NAME`` attribute (``Sdf.ValueTypeNames``)."""
    return {"int": "Int", "float": "Float", "bool": "Bool", "string": "String", "color3f": "Color3f"}[
        _USD_TYPE[setting.kind]]


def from_usd(lookup: Callable[[str], Any]) -> dict:
    """The settings authored on a stage: ``lookup(name)`` returns the authored value of
    ``whitted:NAME`` or ``None``. Values are coerced; a bad one raises :class:`SettingError`."""
    out = {}
    for s in SETTINGS:
        if not s.usd:
            continue
        v = lookup(s.name)
        if v is not None:
            out[s.name] = s.coerce(v)
    return out


def to_usd(setting: Setting, value: Any) -> Any:
    """A coerced value as it is authored in USD (a colour as a 3-tuple, a list as a string)."""
    return ",".join(value) if setting.kind == "list" else value


# --- tables ------------------------------------------------------------------------------------------


def markdown_table(settings: Iterable[Setting] = SETTINGS) -> str:
    """The README's parameter table (every setting is also the USD attribute ``whitted:NAME``)."""
    rows = ["| parameter | type | default | range | `whitted render` | Blender | meaning |",
            "|---|---|---|---|---|---|---|"]
    for s in settings:
        meaning = f"{s.doc} {s.details}".strip().replace("|", "\\|")
        rng = s.range_text().replace("|", "\\|")
        cli = f"`{s.cli}`" if s.cli else ""
        blender = s.blender or f"from {s.blender_from}"
        rows.append(f"| `{s.name}` | {_README_TYPE[s.kind]} | `{s.to_text(s.default)}` | {rng} | {cli} | {blender} "
                    f"| {meaning} |")
    return "\n".join(rows) + "\n"


def rst_table(settings: Iterable[Setting] = SETTINGS, indent: str = "    ") -> str:
    """The ``.. pluginparameters::`` block of the plugin docstring, Mitsuba's format."""
    lines = [".. pluginparameters::", ""]
    for s in settings:
        text = f"{s.doc} {s.details}".strip().replace("`", "``").replace("````", "``")
        lines += [f" * - {s.name}", f"   - {_MITSUBA_TYPE[s.kind]}", f"   - {text} (Default: {s.to_text(s.default)})"]
    return "\n".join(indent + line if line else "" for line in lines)


README_BEGIN = "<!-- settings-table: generated by scripts/update_readme.py from whitted_plugin/settings.py -->"
README_END = "<!-- /settings-table -->"


def readme_section() -> str:
    return f"{README_BEGIN}\n{markdown_table()}{README_END}"
