#!/usr/bin/python3
"""Figures of a sweep (tools/ncs sweep; docs/STUDIES.md).

  sweep_plot.py DIR [--title TEXT]

Reads DIR/sweep.json and DIR/results.csv and writes into DIR/figures/ (PNG):
  metric_<name>.png  each metric over the swept parameters: a line plot over the first numeric swept
                     parameter (one line per value of the other swept parameters), or a heat map when
                     two numeric parameters are swept (one panel per value of the others, up to 6)
  tradeoff.png       communication (bits per sample, uplink + downlink) against control performance
                     (ultimate band, max |x1 - x_s| over the last quarter): a marker shape per value of
                     the non-numeric swept parameters, the colour the first numeric one
  bound.png          where condition (49) holds: the Theorem 1 bound against the measured max ||z||
Only rows with status ok are drawn; the number of failed points is written on each figure.
"""
import argparse
import csv
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

METRICS = [("final_error", "|x1(T) - x_s|"), ("overshoot", "overshoot (relative)"),
           ("ultimate_band", "ultimate band max |x1 - x_s|, last quarter"),
           ("max_z_after_transient", "max ||z|| after the transient"),
           ("bits_per_sample_up", "uplink bits per sample"), ("bits_per_sample_down", "downlink bits per sample"),
           ("transmissions_up", "uplink transmissions"), ("transmissions_down", "downlink transmissions"),
           ("margin_49", "margin of condition (49)")]


def num(v):
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def short(path):
    """A readable label of an override path: its last two components (both of a 'a+b' pair's first)."""
    p = path.split("+")[0]
    parts = [q for q in p.split(".") if q != "*"]
    label = ".".join(parts[-2:]) if len(parts) > 1 else p
    return label + (" (all)" if "+" in path else "")


def axes_of(paths, rows):
    """(numeric swept paths with > 1 value, the other swept paths with > 1 value)."""
    numeric, other = [], []
    for p in paths:
        vals = {r[p] for r in rows}
        if len(vals) < 2:
            continue
        (numeric if all(num(v) is not None for v in vals) else other).append(p)
    return numeric, other


def group_key(r, paths):
    return tuple(r[p] for p in paths)


def group_label(key, paths):
    return ", ".join(f"{short(p)}={v}" for p, v in zip(paths, key)) or "all"


def note_failed(fig, failed):
    if failed:
        fig.text(0.99, 0.01, f"{failed} failed point(s) not drawn", ha="right", va="bottom", fontsize=8, color="red")


def save(fig, out, name, failed):
    """The figure, with its note of failed points, as out/name; returns the path."""
    note_failed(fig, failed)
    fig.tight_layout()
    path = os.path.join(out, name)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def line_plot(ax, rows, x, groups, metric):
    keys = sorted({group_key(r, groups) for r in rows})
    for k in keys:
        pts = sorted((num(r[x]), num(r[metric])) for r in rows
                     if group_key(r, groups) == k and num(r[metric]) is not None)
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", ms=3, label=group_label(k, groups))
    ax.set_xlabel(short(x))
    ax.grid(True, alpha=0.3)
    if len(keys) > 1:
        ax.legend(fontsize=7)


def heat_map(fig, rows, x, y, groups, metric, title):
    keys = sorted({group_key(r, groups) for r in rows})[:6]
    xs = sorted({num(r[x]) for r in rows})
    ys = sorted({num(r[y]) for r in rows})
    axs = fig.subplots(1, len(keys), squeeze=False)[0]
    for ax, k in zip(axs, keys):
        grid = [[float("nan")] * len(xs) for _ in ys]
        for r in rows:
            if group_key(r, groups) == k and num(r[metric]) is not None:
                grid[ys.index(num(r[y]))][xs.index(num(r[x]))] = num(r[metric])
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(xs)))
        ax.set_xticklabels([f"{v:.3g}" for v in xs], rotation=60, fontsize=7)
        ax.set_yticks(range(len(ys)))
        ax.set_yticklabels([f"{v:.3g}" for v in ys], fontsize=7)
        ax.set_xlabel(short(x))
        ax.set_ylabel(short(y))
        ax.set_title(group_label(k, groups), fontsize=8)
        fig.colorbar(im, ax=ax)
    fig.suptitle(title)


def metric_figures(out, rows, paths, failed, title):
    numeric, other = axes_of(paths, rows)
    made = []
    if not numeric and not other:
        return made
    for metric, label in METRICS:
        if not any(num(r[metric]) is not None for r in rows):
            continue
        fig = plt.figure(figsize=(7 if len(numeric) < 2 else 4 + 3 * min(6, max(1, len(other) + 1)), 4.5))
        if len(numeric) >= 2:
            heat_map(fig, rows, numeric[0], numeric[1], other + numeric[2:], metric, f"{title}: {label}")
        elif numeric:
            ax = fig.add_subplot(1, 1, 1)
            line_plot(ax, rows, numeric[0], other, metric)
            ax.set_ylabel(label)
            ax.set_title(title)
        else:  # only categorical parameters: a bar per point
            ax = fig.add_subplot(1, 1, 1)
            keys = [group_key(r, other) for r in rows if num(r[metric]) is not None]
            vals = [num(r[metric]) for r in rows if num(r[metric]) is not None]
            ax.bar(range(len(vals)), vals)
            ax.set_xticks(range(len(vals)))
            ax.set_xticklabels([group_label(k, other) for k in keys], rotation=30, ha="right", fontsize=7)
            ax.set_ylabel(label)
            ax.set_title(title)
        made.append(save(fig, out, f"metric_{metric}.png", failed))
    return made


def tradeoff_figure(out, rows, paths, failed, title):
    """Scatter of bits per sample against the ultimate band: a marker shape per group (the non-numeric swept
    parameters), the colour the first numeric swept parameter."""
    numeric, other = axes_of(paths, rows)
    along = numeric[0] if numeric else None
    groups = other + numeric[1:]
    fig, ax = plt.subplots(figsize=(7.5, 5))
    markers = "osD^vP*X"
    sc = None
    vals = [num(r[along]) for r in rows] if along else []
    lo, hi = (min(vals), max(vals)) if vals else (0.0, 1.0)
    for n, k in enumerate(sorted({group_key(r, groups) for r in rows})):
        pts = []
        for r in rows:
            if group_key(r, groups) != k or num(r["ultimate_band"]) is None:
                continue
            b = (num(r["bits_per_sample_up"]) or 0.0) + (num(r["bits_per_sample_down"]) or 0.0)
            pts.append((b, num(r["ultimate_band"]), num(r[along]) if along else 0.0))
        if not pts:
            continue
        sc = ax.scatter([p[0] for p in pts], [p[1] for p in pts], c=[p[2] for p in pts], cmap="viridis", vmin=lo,
                        vmax=hi, marker=markers[n % len(markers)], s=36, edgecolors="k", linewidths=0.4,
                        label=group_label(k, groups))
    if sc is not None and along:
        fig.colorbar(sc, ax=ax, label=short(along))
    ax.set_xlabel("bits per sample (uplink + downlink, transmitted)")
    ax.set_ylabel("ultimate band max |x1 - x_s| (last quarter)")
    ax.set_title(f"{title}: communication against control performance", fontsize=10)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    return [save(fig, out, "tradeoff.png", failed)]


def bound_figure(out, rows, paths, failed, title):
    held = [r for r in rows if r["condition_49"] == "true" and num(r["bound"]) is not None]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    numeric, other = axes_of(paths, rows)
    if not held:
        ax.text(0.5, 0.5, "condition (49) holds at no point of this sweep", ha="center", va="center",
                transform=ax.transAxes)
        ax.set_axis_off()
    else:
        x = numeric[0] if numeric else None
        groups = other + numeric[1:]
        for k in sorted({group_key(r, groups) for r in held}):
            g = sorted((r for r in held if group_key(r, groups) == k), key=lambda r: num(r[x]) if x else 0)
            xs = [num(r[x]) if x else i for i, r in enumerate(g)]
            lab = group_label(k, groups)
            line = ax.plot(xs, [num(r["bound"]) for r in g], "-", label=f"Theorem 1 bound {lab}")[0]
            ax.plot(xs, [num(r["max_z_after_transient"]) for r in g], "o", color=line.get_color(), ms=4,
                    label=f"measured max ||z|| {lab}")
        ax.set_yscale("log")
        ax.set_xlabel(short(x) if x else "point")
        ax.set_ylabel("||z|| after the transient")
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=7)
        ax.set_title(f"{title}: where (49) holds ({len(held)} of {len(rows)} points)")
    return [save(fig, out, "bound.png", failed)]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir")
    ap.add_argument("--title")
    a = ap.parse_args()
    try:
        with open(os.path.join(a.dir, "sweep.json")) as f:
            spec = json.load(f)
        with open(os.path.join(a.dir, "results.csv"), newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, ValueError) as e:
        print(f"sweep_plot: {a.dir}: {e}", file=sys.stderr)
        return 2
    ok = [r for r in rows if r["status"] == "ok"]
    failed = len(rows) - len(ok)
    out = os.path.join(a.dir, "figures")
    os.makedirs(out, exist_ok=True)
    title = a.title or os.path.splitext(os.path.basename(spec["scenario"]))[0]
    made = []
    if ok:
        made += metric_figures(out, ok, spec["paths"], failed, title)
        made += tradeoff_figure(out, ok, spec["paths"], failed, title)
        made += bound_figure(out, ok, spec["paths"], failed, title)
    print(f"sweep_plot: {len(made)} figure(s) in {out}" + ("" if ok else " (no successful point)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
