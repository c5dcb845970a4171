"""What a run reports: progress, its summary table, warnings about missing records, and
summary.json rebuilt from the run's files (ncs-summarize)."""
import json
import os
import subprocess
import sys

from .paths import binary, log


def show_progress(out, duration):
    try:
        with open(os.path.join(out, "progress.json")) as f:
            p = json.load(f)
        ts = list(p["loops"].values())
        t = min(ts) if ts else 0.0
        sys.stderr.write(f"\rncs: simulated time {t:7.2f} / {duration:.2f} s ({len(ts)} loop(s))   ")
        sys.stderr.flush()
    except (OSError, ValueError, KeyError):
        pass


def fmt(x, spec):
    return format(x, spec) if isinstance(x, (int, float)) else "  n/a"


def warn_incomplete_records(s, info):
    """Says so when records are missing: per topic, the samples the recorder lost (real time:
    the middleware's count and gaps in the writers' sequence numbers) and, in lockstep, rows
    missing from 0..N. Falls back to the state count for summaries without "records"."""
    per_period = 1.0 if info.get("mode") == "lockstep" else float(info.get("state_rate_factor", 1.0))
    expected = int(round(float(info["duration"]) / float(info["period"]) * per_period))
    for l in s.get("loops", []):
        recs = l.get("records")
        if recs is None:
            got = l.get("samples") or 0
            if expected > 0 and got < 0.99 * expected:
                log(f"warning: loop {l['name']}: the recorder kept {got} of about {expected} states; its records and "
                    f"figures are incomplete (recorder short of CPU? see docs/TOPICS.md)")
            continue
        lost = {t: r.get("lost", 0) for t, r in recs.items() if r.get("lost", 0)}
        missing = {t: r.get("missing", 0) for t, r in recs.items() if r.get("missing", 0)}
        if lost:
            log(f"warning: loop {l['name']}: the recorder lost {sum(lost.values())} samples ("
                + ", ".join(f"{t} {n}" for t, n in sorted(lost.items())) + "); its records and figures are incomplete"
                + (" (recording.allow_loss: true)" if s.get("status") == "ok" else ""))
        if missing:
            log(f"warning: loop {l['name']}: rows missing from the records: "
                + ", ".join(f"{t} {n} of {recs[t].get('rows', 0) + n}" for t, n in sorted(missing.items())))
    if s.get("status", "ok") != "ok":
        log(f"summary: status {s.get('status')}: {s.get('reason', '')}")


def summarize(out, status=None, reason=None, quiet=True):
    """(Re)writes OUT/summary.json from the run's files with ncs-summarize; True on success."""
    cmd = [binary("ncs-summarize"), out]
    if status:
        cmd += ["--status", status]
    if reason:
        cmd += ["--reason", reason[:2000]]
    if not quiet:
        cmd.append("--print")
    p = subprocess.run(cmd, stdout=None if not quiet else subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if p.returncode != 0:
        log(f"ncs-summarize failed: {p.stderr.strip()}")
    return p.returncode == 0


def print_summary(s):
    print(f"{'loop':<12}{'final x1':>10}{'|e(T)|':>10}{'oversh':>8}{'max|z|':>9}{'bound':>9}{'held':>6}"
          f"{'up bits':>9}{'dn bits':>9}{'misses':>7}{'p99 us':>9}{'late p99':>10}")
    for l in s["loops"]:
        th = l["theorem1"]
        held = {True: "yes", False: "NO", None: "n/a"}[th["held"]]
        print(f"{l['name']:<12}{fmt(l['final_x1'], '10.4f')}{fmt(l['final_error'], '10.4f')}"
              f"{fmt(l['overshoot'], '8.3f')}"
              f"{fmt(l['max_z_after_transient'], '9.4f')}{fmt(th['bound'], '9.3f')}{held:>6}"
              f"{fmt(l['uplink']['bits_ratio'], '9.3f')}{fmt(l['downlink']['bits_ratio'], '9.3f')}"
              f"{l['deadline_misses']:>7}{fmt(l['latency_us']['p99'], '9.1f')}"
              f"{fmt(l.get('timing', {}).get('lateness_p99_us'), '10.1f')}")
