"""PNG plots of items 4 (scaling) and 5 (adaptive against grid), with matplotlib's Agg backend."""

from __future__ import annotations

from pathlib import Path


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def scaling(s: dict, path: Path) -> Path:
    """Time against resolution, triangle count and max_depth (compile apart), log-log where it helps."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    res = s["resolution"]["rows"]
    ax = axes[0]
    px = [r["pixels"] for r in res]
    ax.loglog(px, [r["median_s"] for r in res], "o-", label="render (warm)")
    ax.loglog(px, [res[0]["median_s"] * p / px[0] for p in px], ":", color="grey", label="linear in pixels")
    ax.set_xlabel("pixels")
    ax.set_ylabel("seconds")
    ax.set_title(f"resolution ({', '.join(str(r['resolution']) for r in res)})")
    ax.legend()

    tri = s["triangles"]["rows"]
    ax = axes[1]
    n = [r["triangles"] for r in tri]
    ax.loglog(n, [r["median_s"] for r in tri], "o-", label="render (warm)")
    ax.loglog(n, [r["load_and_bvh_s"] for r in tri], "s--", label="load + BVH build")
    ax.loglog(n, [tri[0]["median_s"] * k / n[0] for k in n], ":", color="grey", label="linear in triangles")
    ax.set_xlabel("triangles")
    ax.set_ylabel("seconds")
    ax.set_title(f"triangles (slope {s['triangles']['slope_time_vs_triangles']:.2f}: Embree BVH)")
    ax.legend()

    dep = s["max_depth"]["rows"]
    ax = axes[2]
    d = [r["max_depth"] for r in dep]
    ax.plot(d, [r["compile_ms"] / 1e3 for r in dep], "o-", label="compile (cold cache)")
    ax.plot(d, [r["warm_s"] for r in dep], "s-", label="render (warm)")
    ax.plot(d, [dep[0]["compile_ms"] / 1e3 * k / d[0] for k in d], ":", color="grey", label="compile, linear")
    ax.set_xlabel("max_depth")
    ax.set_ylabel("seconds")
    ax.set_title("max_depth")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def adaptive(a: dict, path: Path) -> Path:
    """Primary rays and error of each antialiasing configuration."""
    plt = _pyplot()
    rows = a["rows"]
    labels = [r["config"] for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    axes[0].bar(labels, [r["primary"] for r in rows], color=["grey", "tab:blue", "tab:orange"][: len(rows)])
    axes[0].axhline(0.35 * rows[0]["primary"], color="red", ls=":", label="35 % of grid 4x4")
    axes[0].set_ylabel("primary rays")
    axes[0].legend()
    axes[1].bar(labels, [r["rmse"] for r in rows], color=["grey", "tab:blue", "tab:orange"][: len(rows)])
    axes[1].axhline(rows[0]["rmse"], color="red", ls=":", label="grid 4x4")
    axes[1].set_ylabel(f"RMSE against {a['reference']}")
    axes[1].legend()
    fig.suptitle(f"adaptive against grid, classic scene {a['resolution'][0]}x{a['resolution'][1]}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
