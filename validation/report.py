"""The report: ``DIR/index.html`` (offline, no scripts), PNGs and EXRs beside it, ``DIR/results.json``.

Layout::

    DIR/index.html            summary table, then one section per case
    DIR/results.json          the same numbers for machines
    DIR/img/<case>/<k>_*.png  rendered, reference, difference heat map, FLIP map; plots
    DIR/exr/<case>/<k>.exr    raw float data: test, reference and difference channels
"""

from __future__ import annotations

import html
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from .case import Comparison, Plot
from .metrics import flip, to_srgb
from .runner import CaseRun, SuiteRun

EXCLUDED_GREY = np.array([0.5, 0.5, 0.5])


def _write_png(path: Path, rgb01: np.ndarray) -> None:
    """An 8-bit PNG of display values in [0, 1] (already encoded)."""
    data = np.ascontiguousarray(np.clip(rgb01[..., :3], 0, 1) * 255 + 0.5, dtype=np.uint8)
    buf = oiio.ImageBuf(data)
    if not buf.write(str(path), oiio.UINT8):
        raise OSError(f"cannot write '{path}': {buf.geterror()}")


def _write_exr(path: Path, layers: dict[str, np.ndarray]) -> None:
    planes, names = [], []
    for prefix, img in layers.items():
        img = img[..., None] if img.ndim == 2 else img
        chans = ["R", "G", "B"] if img.shape[2] == 3 else ["Y"] if img.shape[2] == 1 else [f"C{i}" for i in
                                                                                         range(img.shape[2])]
        planes.append(img.astype(np.float32))
        names += [f"{prefix}.{c}" for c in chans]
    data = np.ascontiguousarray(np.concatenate(planes, axis=2))
    buf = oiio.ImageBuf(data)
    buf.specmod().channelnames = names
    if not buf.write(str(path), oiio.FLOAT):
        raise OSError(f"cannot write '{path}': {buf.geterror()}")


def _colormap(values: np.ndarray, lo: float, hi: float, name: str) -> np.ndarray:
    from matplotlib import colormaps

    x = (values - lo) / (hi - lo) if hi > lo else np.zeros_like(values)
    return colormaps[name](np.clip(x, 0, 1))[..., :3]


def _grey_out(rgb: np.ndarray, excluded: np.ndarray | None) -> np.ndarray:
    if excluded is None:
        return rgb
    out = rgb.copy()
    out[excluded] = 0.6 * out[excluded] + 0.4 * EXCLUDED_GREY
    return out


def _comparison_files(c: Comparison, folder: Path, exr_folder: Path, k: int) -> dict:
    test, refimg = np.asarray(c.test, np.float64), np.asarray(c.reference, np.float64)
    diff = np.abs(test - refimg)
    files = {}
    if c.scalar:
        lo = float(min(test.min(), refimg.min()))
        hi = float(max(test.max(), refimg.max()))
        shown = {"test": _colormap(test, lo, hi, "viridis"), "ref": _colormap(refimg, lo, hi, "viridis")}
        dmax = float(diff.max())
        scale = f"values {lo:.4g} .. {hi:.4g} (viridis); |difference| 0 .. {dmax:.3g}"
        flip_mean = None
    else:
        shown = {"test": to_srgb(test), "ref": to_srgb(refimg)}
        diff = diff.max(axis=2)
        dmax = float(diff.max())
        scale = f"sRGB, clamped to [0, 1]; |difference| (max over channels) 0 .. {dmax:.3g}"
        flip_mean, fmap = flip(test, refimg)
        _write_png(folder / f"{k}_flip.png", fmap)
        files["flip"] = f"{k}_flip.png"
    shown["diff"] = _colormap(diff, 0.0, dmax if dmax > 0 else 1.0, "inferno")
    for key in ("test", "ref", "diff"):
        _write_png(folder / f"{k}_{key}.png", _grey_out(shown[key], c.excluded if key != "diff" else None))
        files[key] = f"{k}_{key}.png"
    _write_exr(exr_folder / f"{k}.exr", {"test": test, "reference": refimg, "difference": test - refimg})
    files["exr"] = f"{k}.exr"
    return {"files": files, "scale": scale, "flip": flip_mean, "max_abs_difference": dmax}


def _plot(p: Plot, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.0), dpi=110)
    for i, (name, (x, y)) in enumerate(p.series.items()):
        colour = f"C{i}"
        ax.loglog(x, y, "o-", color=colour, label=name)
        if name in p.expected:
            xs = np.array([x[0], x[-1]], float)
            ax.loglog(xs, y[0] * (xs / xs[0]) ** p.expected[name], "--", color=colour, alpha=0.6,
                      label=f"{name}: slope {p.expected[name]:+.2f}")
    ax.set_xlabel(p.xlabel)
    ax.set_ylabel(p.ylabel)
    ax.set_title(p.title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _slug(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name)


def _json_safe(x):
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return _json_safe(x.item())
    return x


CSS = """
body{font:14px/1.45 system-ui,sans-serif;margin:2em auto;max-width:1200px;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:3px 7px;text-align:left;
vertical-align:top}th{background:#f3f3f3}.pass{color:#070;font-weight:bold}.fail,.error{color:#b00;font-weight:bold}
.skip{color:#a60;font-weight:bold}.info{color:#666}figure{display:inline-block;margin:0 8px 8px 0;text-align:center}
figure img{width:200px;image-rendering:pixelated;border:1px solid #ddd}figcaption{font-size:12px;max-width:200px}
.plot img{width:520px;image-rendering:auto}pre{background:#f7f7f7;padding:.5em;overflow:auto;font-size:12px}
code{font-size:12px}.num{font-family:monospace}
"""


def write_report(suite: SuiteRun, folder: str | os.PathLike) -> Path:
    """Write the whole report; returns the path of ``index.html``."""
    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    results = {"suite": suite.suite, "passed": suite.passed, "seconds": round(suite.seconds, 3),
               "created": time.strftime("%Y-%m-%d %H:%M:%S"), "machine": platform.platform(),
               "variant": _variant(), "cases": []}
    sections = []
    rows = []
    for run in suite.runs:
        slug = _slug(run.case.name)
        entry = {"name": run.case.name, "kind": run.case.kind, "description": run.case.description,
                 "status": run.status, "seconds": round(run.seconds, 3), "reason": run.reason,
                 "metrics": [], "comparisons": [], "plots": [], "notes": []}
        body = [f'<h2 id="{slug}">{html.escape(run.case.name)} '
                f'<span class="{run.status}">{run.status.upper()}</span></h2>',
                f"<p>{html.escape(run.case.description)}</p>"]
        if run.outcome is None:
            rows.append(_row(run, slug, None))
            body.append(f"<pre>{html.escape(run.reason)}</pre>")
        else:
            out = run.outcome
            img_dir, exr_dir = root / "img" / slug, root / "exr" / slug
            img_dir.mkdir(parents=True, exist_ok=True)
            exr_dir.mkdir(parents=True, exist_ok=True)
            for m in out.metrics:
                entry["metrics"].append(m.to_json())
                rows.append(_row(run, slug, m))
            for k, c in enumerate(out.comparisons):
                info = _comparison_files(c, img_dir, exr_dir, k)
                entry["comparisons"].append({"title": c.title, "scalar": c.scalar, "flip": info["flip"],
                                             "max_abs_difference": info["max_abs_difference"],
                                             "excluded_pixels": int(np.sum(c.excluded)) if c.excluded is not None
                                             else 0,
                                             "files": {k2: f"img/{slug}/{v}" if k2 != "exr" else f"exr/{slug}/{v}"
                                                       for k2, v in info["files"].items()}})
                body.append(_figures(c, slug, info))
            for k, p in enumerate(out.plots):
                name = f"plot_{k}.png"
                _plot(p, img_dir / name)
                entry["plots"].append({"title": p.title, "file": f"img/{slug}/{name}", "series": p.series,
                                       "expected_slopes": p.expected})
                body.append(f'<figure class="plot"><img src="img/{slug}/{name}" alt="{html.escape(p.title)}">'
                            f"<figcaption>{html.escape(p.title)}</figcaption></figure>")
            body.append(_metric_table(out.metrics))
            for n in out.notes:
                entry["notes"].append(n)
                body.append(f"<p class=info>{html.escape(n)}</p>")
        results["cases"].append(entry)
        sections.append("\n".join(body))
    counts = {s: sum(r.status == s for r in suite.runs) for s in ("pass", "fail", "error", "skip")}
    verdict = "PASS" if suite.passed else "FAIL"
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>whitted validation: {verdict}</title>
<style>{CSS}</style></head><body>
<h1>whitted validation report &mdash; <span class="{verdict.lower()}">{verdict}</span></h1>
<p>Suite <b>{html.escape(suite.suite)}</b>, {len(suite.runs)} cases: {counts['pass']} passed, {counts['fail']} failed,
{counts['error']} errors, {counts['skip']} skipped; {suite.seconds:.1f} s on {html.escape(results['machine'])},
variant {html.escape(results['variant'])}, {html.escape(results['created'])}.
Numbers for machines: <a href="results.json">results.json</a>.
Each case's images: rendered, reference, |difference| heat map, and NVIDIA FLIP (LDR, sRGB) map;
pixels left out of a check (ill-conditioned there: grazing rays, octant boundaries, a shadow's edge)
are greyed. Raw float data is in <code>exr/</code>.</p>
<table><tr><th>case</th><th>reference</th><th>metric</th><th>value</th><th>tolerance</th><th>pass</th>
<th>time (s)</th></tr>
{''.join(rows)}
</table>
{''.join(f'<section>{s}</section>' for s in sections)}
</body></html>
"""
    index = root / "index.html"
    index.write_text(page, encoding="utf-8")
    (root / "results.json").write_text(json.dumps(_json_safe(results), indent=1), encoding="utf-8")
    return index


def _variant() -> str:
    import mitsuba as mi

    return str(mi.variant())


def _row(run: CaseRun, slug: str, m) -> str:
    case = f'<a href="#{slug}">{html.escape(run.case.name)}</a>'
    if m is None:
        reason = html.escape(run.reason.splitlines()[0] if run.reason else "")
        return (f"<tr><td>{case}</td><td>{html.escape(run.case.kind)}</td><td colspan=3>{reason}</td>"
                f'<td class="{run.status}">{run.status}</td><td class=num>{run.seconds:.2f}</td></tr>')
    status = "info" if m.op == "info" else ("pass" if m.passed else "fail")
    return (f"<tr><td>{case}</td><td>{html.escape(run.case.kind)}</td><td>{html.escape(m.name)}</td>"
            f"<td class=num>{_num(m.value)}{(' ' + m.unit) if m.unit else ''}</td>"
            f"<td class=num>{html.escape(m.tolerance_text())}</td><td class={status}>{status}</td>"
            f"<td class=num>{run.seconds:.2f}</td></tr>")


def _num(v) -> str:
    if v is None:
        return "-"
    v = float(v)
    if v.is_integer() and abs(v) < 1e9:
        return str(int(v))
    return f"{v:.4g}"


def _metric_table(metrics) -> str:
    rows = "".join(
        f"<tr><td>{html.escape(m.name)}</td><td class=num>{_num(m.value)}</td>"
        f"<td class=num>{html.escape(m.tolerance_text())}</td>"
        f"<td class={'info' if m.op == 'info' else ('pass' if m.passed else 'fail')}>"
        f"{'info' if m.op == 'info' else ('pass' if m.passed else 'fail')}</td><td>{html.escape(m.basis)}</td></tr>"
        for m in metrics)
    return (f"<table><tr><th>metric</th><th>value</th><th>tolerance</th><th>pass</th><th>tolerance based on</th></tr>"
            f"{rows}</table>")


def _figures(c: Comparison, slug: str, info: dict) -> str:
    f = info["files"]
    items = [("test", c.test_label), ("ref", c.reference_label), ("diff", "|difference|")]
    if "flip" in f:
        items.append(("flip", f"FLIP map (mean {info['flip']:.4f})"))
    figs = "".join(f'<figure><img src="img/{slug}/{f[k]}" alt="{html.escape(c.title)}: {html.escape(label)}">'
                   f"<figcaption>{html.escape(label)}</figcaption></figure>" for k, label in items)
    return (f"<h3>{html.escape(c.title)}</h3><div>{figs}</div><p class=info>{html.escape(info['scale'])}; raw data "
            f'<a href="exr/{slug}/{f["exr"]}">{html.escape(f["exr"])}</a></p>')
