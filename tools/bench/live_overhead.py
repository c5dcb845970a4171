#!/usr/bin/python3
"""What a live viewer costs the loop (docs/LIVE.md): the same scenario run in alternating pairs,
without and with a viewer attached (`ncs run --live` plus a headless chromium that keeps the page
open, polling 20 times a second and redrawing its charts), in the same session:

  lockstep   scenarios/section5.yaml: steps/s = the plant's k over the receive times of
             state.csv (as tools/bench/run_bench.py), over the window the viewer was polling
  realtime   scenarios/section5_realtime.yaml at 100 Hz: p99 of the sensor-to-actuator latency
             (input.csv send_ns - sensor_ns) over that window; deadline misses of the run

Each figure is the median over the rounds; the result is the ratio with / without viewer.
Runs inside a private network namespace (re-executes itself in one as root).

  tools/bench/live_overhead.py [--rounds 3] [--lockstep-s 300] [--realtime-s 20] [--out DIR]
                               [--only lockstep|realtime] [--viewer-nice N]
"""
import argparse
import csv
import json
import os
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)
from benchlib.stats import percentile, ratio  # noqa: E402

PYTHON = "/usr/bin/python3"
LAUNCHER = os.path.join(ROOT, "tools", "ncs")
URL_RE = re.compile(r"live view: (http://127\.0\.0\.1:\d+/)")
POLLS_RE = re.compile(r"live view: (\d+) polls answered \(CLOCK_MONOTONIC first (\d+) ns, last (\d+) ns\)")


def log(msg):
    print(f"live_overhead: {msg}", file=sys.stderr, flush=True)


class Viewer:
    """A headless chromium holding the page open (it polls and redraws until killed)."""

    def __init__(self, url, nice=0):
        self.home = tempfile.mkdtemp(prefix="ncs-bench-chromium-")
        cmd = [shutil.which("chromium") or "chromium", "--headless", "--disable-gpu", "--no-first-run",
               f"--user-data-dir={self.home}/profile", "--window-size=1400,1150", url]
        if os.geteuid() == 0:
            cmd.insert(1, "--no-sandbox")
        self.p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                                  env=dict(os.environ, HOME=self.home), preexec_fn=(lambda: os.nice(nice)) if nice else None)

    def stop(self):
        try:
            os.killpg(self.p.pid, signal.SIGTERM)  # its own session: chromium and its helpers only
            self.p.wait(10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(self.p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.p.wait()
        shutil.rmtree(self.home, ignore_errors=True)


VIEWER_NICE = 0  # --viewer-nice


def run(scenario, sets, out, viewer):
    """One launcher run; with viewer, --live on a free port and chromium on the page as soon as
    the server is up (before the units start). Returns (summary, poll window (first_ns, last_ns) or None)."""
    cmd = [PYTHON, LAUNCHER, "run", scenario, "--out", out, "--no-plot", "--quiet"]
    for s in sets:
        cmd += ["--set", s]
    if viewer:
        cmd += ["--live", "0", "--live-keep", "0", "--live-wait", "120"]  # the units start once chromium polls
    env = dict(os.environ, NCS_NO_BUILD="1")
    err_path = out.rstrip("/") + ".stderr"
    with open(err_path, "w") as err:
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, env=env)
        v = None
        try:
            if viewer:
                deadline = time.time() + 60
                while v is None and time.time() < deadline and p.poll() is None:
                    with open(err_path) as f:
                        m = URL_RE.search(f.read())
                    if m:
                        v = Viewer(m.group(1), VIEWER_NICE)
                    time.sleep(0.05)
            p.wait(900)
        finally:
            if v:
                v.stop()
    with open(err_path) as f:
        text = f.read()
    if p.returncode != 0:
        raise SystemExit(f"live_overhead: run failed ({p.returncode}): {' '.join(cmd)}\n{text[-3000:]}")
    with open(os.path.join(out, "summary.json")) as f:
        summary = json.load(f)
    window = None
    if viewer:
        m = POLLS_RE.search(text)
        if not m or int(m.group(1)) < 2:
            raise SystemExit(f"live_overhead: the viewer did not poll ({m.group(0) if m else 'no poll count'})")
        window = (int(m.group(2)), int(m.group(3)), int(m.group(1)))
    return summary, window


def rows(path, cols):
    with open(path, newline="") as f:
        return [tuple(int(float(r[c])) for c in cols) for r in csv.DictReader(f)]


def middle(values, key):
    """The middle 80 % of a run (start-up and end left out) by the time stamp `key`."""
    if not values:
        return values
    t0, t1 = key(values[0]), key(values[-1])
    a, b = t0 + 0.1 * (t1 - t0), t1 - 0.1 * (t1 - t0)
    return [v for v in values if a <= key(v) <= b]


def in_window(values, key, window):
    return values if window is None else [v for v in values if window[0] <= key(v) <= window[1]]


def steps_per_s(out, window):
    st = [r for r in rows(os.path.join(out, "qbot", "state.csv"), ("k", "recv_ns")) if r[1] > 0]
    st = in_window(middle(st, lambda r: r[1]), lambda r: r[1], window)
    if len(st) < 2:
        raise SystemExit(f"live_overhead: {out}: too few state rows in the window (viewer attached too late? "
                         "raise --lockstep-s)")
    (k0, t0), (k1, t1) = st[0], st[-1]
    return (k1 - k0) / ((t1 - t0) * 1e-9), k1 - k0


def latency_p99(out, window):
    ins = [r for r in rows(os.path.join(out, "qbot", "input.csv"), ("sensor_ns", "send_ns")) if r[0] > 0 and r[1] > r[0]]
    ins = in_window(middle(ins, lambda r: r[0]), lambda r: r[0], window)
    lat = [(s - a) * 1e-3 for a, s in ins]
    return percentile(lat, 99), percentile(lat, 50), len(lat)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--lockstep-s", type=float, default=300.0, help="simulated seconds of the lockstep run (T = 10 ms)")
    ap.add_argument("--realtime-s", type=float, default=20.0, help="wall seconds of the real-time run")
    ap.add_argument("--out", default=os.path.join(ROOT, "out", "bench-live"))
    ap.add_argument("--only", choices=("lockstep", "realtime"), help="one of the two parts")
    ap.add_argument("--viewer-nice", type=int, default=0, help="run the browser at this nice value (default 0, as a user's)")
    a = ap.parse_args()
    global VIEWER_NICE
    VIEWER_NICE = a.viewer_nice
    if a.rounds < 1 or a.lockstep_s <= 0 or a.realtime_s <= 0:
        ap.error("--rounds, --lockstep-s and --realtime-s must be positive")
    os.makedirs(a.out, exist_ok=True)
    lock = os.path.join(ROOT, "scenarios", "section5.yaml")
    rt = os.path.join(ROOT, "scenarios", "section5_realtime.yaml")
    res = {"lockstep": {"off": [], "on": []}, "realtime": {"off": [], "on": []}}
    for i in range(a.rounds):
        order = ("off", "on") if i % 2 == 0 else ("on", "off")  # alternate: drift of a shared host cancels
        for mode in (order if a.only != "realtime" else ()):
            d = os.path.join(a.out, f"lockstep_{mode}_{i}")
            s, w = run(lock, [f"clock.duration={a.lockstep_s:g}"], d, mode == "on")
            rate, steps = steps_per_s(d, w)
            res["lockstep"][mode].append({"steps_per_s": rate, "steps": steps, "polls": w and w[2]})
            log(f"lockstep round {i} viewer {mode}: {rate:.0f} steps/s over {steps} steps" + (f", {w[2]} polls" if w else ""))
            shutil.rmtree(d, ignore_errors=True)
        for mode in (order if a.only != "lockstep" else ()):
            d = os.path.join(a.out, f"realtime_{mode}_{i}")
            s, w = run(rt, [f"clock.duration={a.realtime_s:g}"], d, mode == "on")
            p99, p50, n = latency_p99(d, w)
            misses = s["loops"][0]["deadline_misses"]
            res["realtime"][mode].append({"p99_us": p99, "p50_us": p50, "samples": n, "deadline_misses": misses,
                                          "polls": w and w[2],
                                          "poll_rate_hz": w and w[2] / max(1e-9, (w[1] - w[0]) * 1e-9)})
            log(f"realtime round {i} viewer {mode}: p99 {p99:.0f} us, p50 {p50:.0f} us over {n} samples, "
                f"{misses} deadline misses" + (f", {w[2]} polls" if w else ""))
            shutil.rmtree(d, ignore_errors=True)
    med = lambda xs, k: statistics.median(x[k] for x in xs) if xs else float("nan")  # noqa: E731
    L, R = res["lockstep"], res["realtime"]
    res["result"] = {
        "lockstep_steps_per_s_off": med(L["off"], "steps_per_s"), "lockstep_steps_per_s_on": med(L["on"], "steps_per_s"),
        "lockstep_ratio_on_off": ratio(med(L["on"], "steps_per_s"), med(L["off"], "steps_per_s")),
        "realtime_p99_us_off": med(R["off"], "p99_us"), "realtime_p99_us_on": med(R["on"], "p99_us"),
        "realtime_p99_ratio_on_off": ratio(med(R["on"], "p99_us"), med(R["off"], "p99_us")),
        "realtime_p50_ratio_on_off": ratio(med(R["on"], "p50_us"), med(R["off"], "p50_us")),
        "realtime_deadline_misses_off": med(R["off"], "deadline_misses"),
        "realtime_deadline_misses_on": med(R["on"], "deadline_misses"),
        "viewer_poll_rate_hz": med(R["on"], "poll_rate_hz"), "rounds": a.rounds,
        "lockstep_s": a.lockstep_s, "realtime_s": a.realtime_s, "viewer_nice": a.viewer_nice,
    }
    with open(os.path.join(a.out, "live_overhead.json"), "w") as f:
        json.dump(res, f, indent=1)
    r = res["result"]
    print(f"| | without viewer | with viewer | ratio |\n|---|---|---|---|\n"
          f"| lockstep steps/s (median of {a.rounds}) | {r['lockstep_steps_per_s_off']:.0f} | "
          f"{r['lockstep_steps_per_s_on']:.0f} | {r['lockstep_ratio_on_off']:.3f} |\n"
          f"| real-time p99 latency [us] (median of {a.rounds}) | {r['realtime_p99_us_off']:.0f} | "
          f"{r['realtime_p99_us_on']:.0f} | {r['realtime_p99_ratio_on_off']:.3f} |\n"
          f"| real-time deadline misses (median) | {r['realtime_deadline_misses_off']:g} | "
          f"{r['realtime_deadline_misses_on']:g} | |\n"
          f"\nviewer (nice {a.viewer_nice}) polls: {r['viewer_poll_rate_hz']:.1f} per second; "
          f"details in {a.out}/live_overhead.json")
    return 0


if __name__ == "__main__":
    if os.geteuid() == 0 and not os.environ.get("NCS_IN_NETNS") and shutil.which("unshare"):
        script = "ip link set lo up && ip link set lo multicast on && exec \"$@\""
        os.execvpe("unshare", ["unshare", "-n", "--", "sh", "-c", script, "sh", PYTHON, os.path.abspath(__file__)]
                   + sys.argv[1:], dict(os.environ, NCS_IN_NETNS="1"))
    sys.exit(main())
