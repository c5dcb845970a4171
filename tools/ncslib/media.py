"""ncs media-sweep: final error against the number of loops on a shared medium (docs/NETWORKS.md).

The scenario's first `loops` entry is replicated 1..N times (its `replicate`), each count run
with ncs-sim (the lockstep reference, exact and fast) once per variant of the scenario; the
figure shows, per variant, the worst and the mean final error |x1(T) - x_s| over the loops and
the medium's utilization. sweep.json holds the numbers.
"""
import json
import os
import subprocess
import tempfile

import yaml

from .bootstrap import bootstrap
from .paths import OUT_BASE, PYTHON, binary, data_path


def parse_counts(text):
    if ".." in text:
        a, b = text.split("..", 1)
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",") if x]


def sweep(scenario, counts, variants, sets, out):
    with open(scenario) as f:
        doc = yaml.safe_load(f)
    if not isinstance(doc, dict) or not doc.get("loops"):
        raise SystemExit(f"ncs: {scenario}: expected a scenario with 'loops'")
    if not variants:
        variants = [(v["name"], v.get("set", [])) for v in doc.get("variants") or []] or [("base", [])]
    doc.pop("variants", None)
    rows = []
    with tempfile.TemporaryDirectory(prefix="ncs-sweep-") as tmp:
        for n in counts:
            doc["loops"][0]["replicate"] = n
            path = os.path.join(tmp, f"n{n}.yaml")
            with open(path, "w") as f:
                yaml.safe_dump(doc, f, sort_keys=False)
            for name, vsets in variants:
                d = os.path.join(out, f"{name}-n{n}")
                os.makedirs(d, exist_ok=True)
                cmd = [binary("ncs-sim"), path, "--out", d, "--quiet"] + [x for s in sets + vsets for x in ("--set", s)]
                if subprocess.run(cmd).returncode != 0:
                    raise SystemExit(f"ncs: ncs-sim failed for {name} with {n} loops")
                with open(os.path.join(d, "summary.json")) as f:
                    s = json.load(f)
                errs = [l["final_error"] for l in s["loops"]]
                media = s.get("media") or [{}]
                rows.append({"variant": name, "loops": n, "final_error_max": max(errs),
                             "final_error_mean": sum(errs) / len(errs),
                             "utilization": media[0].get("utilization"), "drops": media[0].get("drops"),
                             "queue_delay_p99": media[0].get("queue_delay_p99")})
                print(f"{name:12s} loops {n:2d}: final error max {max(errs):.3g}, utilization "
                      f"{media[0].get('utilization', float('nan')):.3f}, drops {media[0].get('drops')}")
    with open(os.path.join(out, "sweep.json"), "w") as f:
        json.dump(rows, f, indent=1)
    return rows


def cmd_media_sweep(a):
    bootstrap()
    out = a.out or os.path.join(OUT_BASE, os.path.splitext(os.path.basename(a.scenario))[0] + "-sweep")
    os.makedirs(out, exist_ok=True)
    variants = []
    for v in a.variant or []:
        name, _, rest = v.partition(":")
        variants.append((name, [x for x in rest.split(",") if x]))
    sweep(a.scenario, parse_counts(a.loops), variants, a.set or [], out)
    code = subprocess.run([PYTHON, data_path("tools", "plot.py"), "--sweep", os.path.join(out, "sweep.json"),
                           "--out", out]).returncode
    print(f"ncs: sweep figures and numbers in {out}")
    return code


def register(sub):
    p = sub.add_parser("media-sweep", help="final error against the number of loops on a shared medium (ncs-sim)")
    p.add_argument("scenario")
    p.add_argument("--loops", default="1..12", help="counts: A..B or a comma list (default 1..12)")
    p.add_argument("--variant", action="append", metavar="NAME:PATH=VALUE[,PATH=VALUE]",
                   help="default: the scenario's variants")
    p.add_argument("--set", action="append", metavar="PATH=VALUE")
    p.add_argument("--out")
    p.set_defaults(f=cmd_media_sweep)
