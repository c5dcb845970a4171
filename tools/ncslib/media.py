"""ncs media-sweep: final error against the number of loops on a shared medium (docs/NETWORKS.md).

The scenario's first `loops` entry is replicated 1..N times: per variant of the scenario, one
`ncs sweep --grid loops.0.replicate=1,..,N` with ncs-sim (the lockstep reference, exact and fast;
its results.csv in OUT/<variant>/). The figure shows, per variant, the worst and the mean final
error |x1(T) - x_s| over the loops and the medium's utilization; sweep.json holds the numbers.
"""
import json
import os

import yaml

from . import figures
from .bootstrap import bootstrap
from .paths import OUT_BASE
from .sweep import SweepError
from .sweep import sweep as point_sweep


def parse_counts(text):
    if ".." in text:
        a, b = text.split("..", 1)
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",") if x]


def sweep(scenario, counts, variants, sets, out):
    """One `ncs sweep` per variant over loops.0.replicate (ncs-sim); the rows of sweep.json."""
    with open(scenario) as f:
        doc = yaml.safe_load(f)
    if not isinstance(doc, dict) or not doc.get("loops"):
        raise SystemExit(f"ncs: {scenario}: expected a scenario with 'loops'")
    if not variants:
        variants = [(v["name"], v.get("set", [])) for v in doc.get("variants") or []] or [("base", [])]
    grid = "loops.0.replicate=" + ",".join(str(n) for n in counts)
    rows = []
    for name, vsets in variants:
        try:
            _, results = point_sweep(scenario, os.path.join(out, name), grids=[grid], sets=list(sets) + list(vsets),
                                     plot=False)
        except SweepError as e:
            raise SystemExit(f"ncs: media-sweep: {e}")
        for _, r in sorted(results.items()):
            if r["status"] != "ok":
                raise SystemExit(f"ncs: ncs-sim failed for {name} with {r['loops.0.replicate']} loops: {r['reason']}")
            num = lambda k: float(r[k]) if r[k] not in ("", "nan") else None  # noqa: E731
            rows.append({"variant": name, "loops": int(r["loops"]), "final_error_max": num("final_error_max"),
                         "final_error_mean": num("final_error_mean"), "utilization": num("utilization"),
                         "drops": int(float(r["drops"])) if r["drops"] else None,
                         "queue_delay_p99": num("queue_delay_p99")})
            print(f"{name:12s} loops {r['loops']:>2s}: final error max {float(r['final_error_max']):.3g}, utilization "
                  f"{rows[-1]['utilization'] if rows[-1]['utilization'] is not None else float('nan'):.3f}, "
                  f"drops {rows[-1]['drops']}")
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
    code = figures.media_sweep(os.path.join(out, "sweep.json"), out)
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
