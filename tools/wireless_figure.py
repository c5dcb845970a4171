#!/usr/bin/python3
"""A wireless run's link against the robot's distance (docs/NETWORKS.md, scenarios/wireless_qbot.yaml).

  wireless_figure.py RUN [--medium air] [--png OUT.png] [--json OUT.json]

Reads RUN/media/<medium>.csv (one row per frame) and RUN/<loop>/state.csv of every loop on the
medium, and prints per loop the uplink's delivered fraction in four distance bands of its
sender (the distance of position_from from position_to, evaluated here from x1 and the resolved
scenario only for the forms the scenario uses: "x1" / a number), its final error |x1 - x_s| and
the frames' fates by cause. With --png: x1(t) of every loop and the uplink's loss over time (share
of the uplink frames of each 0.5 s not delivered) in one figure.
"""
import argparse
import csv
import json
import math
import os
import sys

import yaml


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def position(expr, x):
    """A position coordinate of the forms the scenario uses: a number or an expression of x1, x2."""
    expr = str(expr)
    try:
        return float(expr)
    except ValueError:
        return float(eval(expr, {"__builtins__": {}}, {f"x{i + 1}": v for i, v in enumerate(x)}))  # noqa: S307


def analyse(run, medium):
    with open(os.path.join(run, "scenario.resolved.yaml")) as f:
        sc = yaml.safe_load(f)
    frames = read_csv(os.path.join(run, "media", medium + ".csv"))
    out = {}
    for loop in sc["loops"]:
        up = loop["uplink"]["network"]
        if up.get("medium") != medium:
            continue
        name = loop["name"]
        state = read_csv(os.path.join(run, name, "state.csv"))
        xs = {int(r["k"]): [float(r["x1"]), float(r["x2"])] for r in state}
        pf, pt = up["position_from"], up["position_to"]

        def dist(k):
            x = xs[k]
            a = (position(pf["x"] or 0, x), position(pf["y"] or 0, x))
            b = (position(pt["x"] or 0, x), position(pt["y"] or 0, x))
            return math.hypot(a[0] - b[0], a[1] - b[1])

        mine = [f for f in frames if f["channel"] == name + ".uplink"]
        fates = {}
        for f in frames:
            if f["channel"].startswith(name + "."):
                key = f["channel"].split(".", 1)[1] + ":" + f["fate"]
                fates[key] = fates.get(key, 0) + 1
        setpoint = float(loop["controller"]["setpoint"])
        last = max(xs)
        out[name] = {
            "frames": [(float(f["offer"]), dist(int(f["k"])), f["fate"] == "delivered") for f in mine],
            "t": [float(r["t"]) for r in state],
            "x1": [float(r["x1"]) for r in state],
            "setpoint": setpoint,
            "final_error": abs(xs[last][0] - setpoint),
            "fates": fates,
        }
    return out


def bands(frames, edges):
    rows = []
    for lo, hi in zip(edges, edges[1:]):
        sel = [ok for _, d, ok in frames if lo <= d < hi]
        rows.append({"from": lo, "to": hi, "frames": len(sel), "delivered": (sum(sel) / len(sel)) if sel else None})
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("--medium", default="air")
    ap.add_argument("--png")
    ap.add_argument("--json")
    ap.add_argument("--bands", default="0,1,2,2.5,3.5", help="distance band edges [m]")
    a = ap.parse_args()
    data = analyse(a.run, a.medium)
    edges = [float(v) for v in a.bands.split(",")]
    report = {}
    for name, d in data.items():
        report[name] = {"bands": bands(d["frames"], edges), "final_error": d["final_error"], "fates": d["fates"],
                        "uplink_delivered": sum(ok for _, _, ok in d["frames"]) / max(1, len(d["frames"]))}
        print(f"{name}: final error {d['final_error']:.4g}, uplink delivered {report[name]['uplink_delivered']:.3f}, "
              f"fates {d['fates']}")
        for b in report[name]["bands"]:
            frac = "-" if b["delivered"] is None else f"{b['delivered']:.3f}"
            print(f"  {b['from']:.2f}..{b['to']:.2f} m: {b['frames']} uplink frames, delivered {frac}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(report, f, indent=1)
    if a.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for name, d in data.items():
            line, = ax1.plot(d["t"], d["x1"], label=f"{name}: x1")
            ax1.axhline(d["setpoint"], color=line.get_color(), ls=":", lw=0.8)
            window = 0.5
            end = max(t for t, _, _ in d["frames"]) if d["frames"] else 0
            ts, loss = [], []
            k = 0
            while k * window <= end:
                sel = [ok for t, _, ok in d["frames"] if k * window <= t < (k + 1) * window]
                if sel:
                    ts.append((k + 0.5) * window)
                    loss.append(1 - sum(sel) / len(sel))
                k += 1
            ax2.step(ts, loss, where="mid", color=line.get_color(), label=f"{name}: uplink frames lost")
        ax1.set_ylabel("x1 [m] (distance from the access point)")
        ax1.legend(loc="lower right")
        ax1.grid(alpha=0.3)
        ax2.set_ylabel("share lost per 0.5 s")
        ax2.set_xlabel("t [s]")
        ax2.set_ylim(-0.02, 1.02)
        ax2.legend(loc="upper left")
        ax2.grid(alpha=0.3)
        fig.suptitle(f"{os.path.basename(os.path.normpath(a.run))}: medium {a.medium}")
        fig.tight_layout()
        fig.savefig(a.png, dpi=110)
        print(f"wrote {a.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
