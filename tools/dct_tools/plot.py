"""Heat maps / response surfaces of a sweep (``dct-sweep plot DIR``).

One PNG per shift (from -> to) found in the results, one panel per metric (default j_peak,
t_shift and the clutch energy E) over two factors x and y: a heat map when the cases lie on a
grid (a full factorial; the other factors' levels averaged, their count printed in the title),
else a triangulated response surface (tricontourf) with the cases as dots (Latin hypercube,
Sobol). Failed cases and shifts without the metric leave their cell blank.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402

from .sweep import CASE_COLUMNS, EXTRA_COLUMNS, SHIFT_COLUMNS, TAIL_COLUMNS, read_results  # noqa: E402

LABELS = {"j_peak": "peak jerk j_peak [m/s³]", "t_shift": "shift time t_shift [s]",
          "E": "clutch energy E [J]", "v_kmh": "vehicle speed at the start [km/h]", "pedal": "pedal [1]",
          "friction_scale": "friction scale [1]", "oil_temp_C": "oil temperature [°C]",
          "grade": "grade [rad]", "gear": "start gear"}
NOT_FACTORS = {n for n, _ in CASE_COLUMNS + EXTRA_COLUMNS + SHIFT_COLUMNS + TAIL_COLUMNS}


def _table(src):
    src = Path(src)
    return pq.read_table(src) if src.suffix == ".parquet" else read_results(src)


def plot_sweep(src, x=None, y=None, metrics=("j_peak", "t_shift", "E"), prefix=None):
    """Writes <prefix><from><to>.png for each shift; returns the paths."""
    rows = _table(src).to_pylist()
    if not rows:
        raise ValueError(f"{src}: no rows")
    factors = [n for n in rows[0] if n not in NOT_FACTORS]
    x = x or (factors[0] if factors else None)
    y = y or (factors[1] if len(factors) > 1 else None)
    for axis, name in (("--x", x), ("--y", y)):
        if name not in factors:
            raise ValueError(f"{axis} {name!r} is not a factor of the sweep ({', '.join(factors)})"
                             if name else f"{src}: the sweep needs two factors to plot")
    for m in metrics:
        if m not in rows[0]:
            raise ValueError(f"metric {m!r} is not a column of the sweep")
    src = Path(src)
    prefix = Path(prefix) if prefix else (src.parent if src.suffix == ".parquet" else src) / "sweep_"
    kinds = sorted({(r["from"], r["to"]) for r in rows if r["from"] is not None})
    paths = []
    for g0, g1 in kinds:
        sel = [r for r in rows if (r["from"], r["to"]) == (g0, g1) and r["error"] is None]
        fig, axes = plt.subplots(1, len(metrics), figsize=(5.2 * len(metrics), 4.4),
                                 squeeze=False)
        for ax, m in zip(axes[0], metrics):
            _panel(ax, sel, x, y, m)
        others = [f for f in factors if f not in (x, y)]
        note = f" (mean over {', '.join(others)})" if others else ""
        fig.suptitle(f"{g0}→{g1} upshifts: {len(sel)} shifts{note}")
        fig.tight_layout()
        path = Path(f"{prefix}{g0}{g1}.png")
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def _panel(ax, rows, x, y, m):
    pts = [(r[x], r[y], r[m]) for r in rows
           if r[m] is not None and np.isfinite(r[m])]
    ax.set_xlabel(LABELS.get(x, x))
    ax.set_ylabel(LABELS.get(y, y))
    ax.set_title(LABELS.get(m, m))
    if not pts:
        ax.text(0.5, 0.5, "no values", ha="center", transform=ax.transAxes)
        return
    xs = sorted({r[x] for r in rows})
    ys = sorted({r[y] for r in rows})
    if len(xs) * len(ys) <= len(rows) and len(xs) > 1 and len(ys) > 1:  # a grid
        grid = np.full((len(ys), len(xs)), np.nan)
        for i, yv in enumerate(ys):
            for j, xv in enumerate(xs):
                vals = [p[2] for p in pts if p[0] == xv and p[1] == yv]
                if vals:
                    grid[i, j] = float(np.mean(vals))
        im = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(grid), cmap="viridis",
                           shading="flat")
    else:
        px, py, pz = (np.array(v, float) for v in zip(*pts))
        im = ax.tricontourf(px, py, pz, levels=12, cmap="viridis") if len(pts) >= 3 else \
            ax.scatter(px, py, c=pz, cmap="viridis")
        ax.plot(px, py, "k.", ms=3)
    ax.figure.colorbar(im, ax=ax)


def _edges(v):
    v = np.asarray(v, float)
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])
