"""ncs sweep: a scenario over a grid of overrides (docs/STUDIES.md).

  points    --grid PATH=v1,v2,... | PATH=start:stop:count (cartesian product, first grid slowest), or
            --points FILE.csv (a header of paths, one point a row); PATH may be several paths joined by
            '+' that take the same value (e.g. both quantizers' delta)
  engines   sim (ncs-sim, default) or emulator (real processes via the launcher, one free DDS domain per
            run), on this machine (--jobs) or on a Dask cluster (--scheduler tcp://HOST:PORT, or
            --dask-local N for a local one)
  results   DIR/results.csv, one row per point, sorted by point index, numbers written with %.10g (the
            metrics of one loop, --loop, then over every loop and the first shared medium); the
            point's row is computed where it ran (run_point), so every engine writes the same row. The
            one column that differs between engines and runs is wall_seconds (the last one).
  resume    --resume skips the points DIR/results.csv already has (ok or failed)
"""
import csv
import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time

from . import figures
from .paths import OUT_BASE, PYTHON, ROOT, binary, log

# The metric columns of results.csv, after `index` and the swept paths. wall_seconds stays last.
METRICS = ["status", "reason", "final_error", "overshoot", "ultimate_band", "max_z_after_transient",
           "bits_per_sample_up", "bits_per_sample_down", "transmissions_up", "transmissions_down",
           "samples", "saturated_inputs", "condition_49", "margin_49", "bound", "bound_held",
           "loops", "final_error_max", "final_error_mean", "utilization", "drops", "queue_delay_p99", "wall_seconds"]
# Columns that naturally differ between two runs of the same point (the engine-identity check ignores them).
TIMING_COLUMNS = ("wall_seconds",)


class SweepError(Exception):
    pass


# ---------------------------------------------------------------- points
def _num(text):
    try:
        return float(text)
    except ValueError:
        raise SweepError(f"expected a number, got '{text}'")


def fmt(v):
    """Deterministic text of a value: %.10g for floats, as is for the rest."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return "%.10g" % v
    return "" if v is None else str(v)


def parse_grid(spec):
    """'PATH=v1,v2' or 'PATH=start:stop:count' -> (PATH, [value text, ...])."""
    if "=" not in spec:
        raise SweepError(f"--grid '{spec}': expected PATH=v1,v2,... or PATH=start:stop:count")
    path, values = spec.split("=", 1)
    path = path.strip()
    if not path or any(not p.strip() for p in path.split("+")):
        raise SweepError(f"--grid '{spec}': empty PATH")
    if values.count(":") == 2 and "," not in values and not values.lstrip().startswith("["):
        a, b, n = values.split(":")
        try:
            start, stop, count = _num(a), _num(b), int(n)
        except (SweepError, ValueError):
            raise SweepError(f"--grid '{spec}': expected start:stop:count with numbers and an integer count")
        if count < 1 or count > 100000:
            raise SweepError(f"--grid '{spec}': expected a count of 1..100000, got {count}")
        vals = [fmt(start)] if count == 1 else [fmt(start + (stop - start) * k / (count - 1)) for k in range(count)]
    else:
        vals = [v.strip() for v in values.split(",")]
        if not vals or any(v == "" for v in vals):
            raise SweepError(f"--grid '{spec}': expected a comma-separated list of values without empty entries")
    return path, vals


def grid_points(grids):
    """The cartesian product of the grids, the first grid slowest: [{path: value}, ...]."""
    points = [{}]
    for path, vals in grids:
        points = [dict(p, **{path: v}) for p in points for v in vals]
    return points


def read_points(path):
    try:
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
    except OSError as e:
        raise SweepError(f"--points {path}: {e.strerror}")
    rows = [r for r in rows if r and not (len(r) == 1 and not r[0].strip()) and not r[0].startswith("#")]
    if len(rows) < 2:
        raise SweepError(f"--points {path}: expected a header of override paths and at least one row")
    head = [h.strip() for h in rows[0]]
    if any(not h for h in head) or len(set(head)) != len(head):
        raise SweepError(f"--points {path}: header: expected distinct, non-empty paths, got {rows[0]}")
    pts = []
    for n, r in enumerate(rows[1:], start=2):
        if len(r) != len(head):
            raise SweepError(f"--points {path}: line {n}: expected {len(head)} values, got {len(r)}")
        pts.append({h: v.strip() for h, v in zip(head, r)})
    return head, pts


def overrides_of(point):
    """{'a+b': v} -> ['a=v', 'b=v']."""
    return [f"{p.strip()}={v}" for key, v in point.items() for p in key.split("+")]


# ---------------------------------------------------------------- one point (runs on the engine's machine)
def _loop_of(summary, name):
    loops = summary.get("loops") or []
    if not loops:
        return None
    if name is None:
        return loops[0]
    for L in loops:
        if L.get("name") == name:
            return L
    return None


def _setpoint_and_tail(run_dir, loop_name, duration):
    """max |x1 - x_s| over the last quarter of the run, from <loop>/state.csv and the resolved scenario."""
    import yaml
    with open(os.path.join(run_dir, "scenario.resolved.yaml")) as f:
        sc = yaml.safe_load(f)
    xs = 0.0
    for L in sc.get("loops", []):
        if L.get("name") == loop_name:
            xs = float((L.get("controller") or {}).get("setpoint", 0.0))
    band, t0 = float("nan"), 0.75 * duration
    with open(os.path.join(run_dir, loop_name, "state.csv"), newline="") as f:
        rd = csv.reader(f)
        head = next(rd)
        it, ix = head.index("t"), head.index("x1")
        for r in rd:
            if float(r[it]) >= t0 - 1e-9:
                e = abs(float(r[ix]) - xs)
                band = e if math.isnan(band) else max(band, e)
    return band


def row_of_run(run_dir, loop_name, wall):
    """The metric columns of a finished run folder."""
    with open(os.path.join(run_dir, "summary.json")) as f:
        s = json.load(f)
    L = _loop_of(s, loop_name)
    if L is None:
        return {"status": "failed", "reason": f"no loop {loop_name!r} in the run's summary", "wall_seconds": wall}
    up, dn, th = L.get("uplink") or {}, L.get("downlink") or {}, L.get("theorem1") or {}
    n = max(1, int(L.get("samples") or 0))
    held = th.get("held")
    row = {"status": s.get("status", "failed"), "reason": s.get("reason") or "",
           "final_error": float(L["final_error"]), "overshoot": float(L["overshoot"]),
           "ultimate_band": _setpoint_and_tail(run_dir, L["name"], float(s["duration"])),
           "max_z_after_transient": float(L["max_z_after_transient"]),
           "bits_per_sample_up": float(up.get("bits_sent", 0)) / max(1, int(up.get("samples") or n)),
           "bits_per_sample_down": float(dn.get("bits_sent", 0)) / max(1, int(dn.get("samples") or n)),
           "transmissions_up": int(up.get("transmissions", 0)), "transmissions_down": int(dn.get("transmissions", 0)),
           "samples": int(L.get("samples") or 0), "saturated_inputs": int(L.get("saturated_inputs") or 0),
           "condition_49": bool(th.get("condition_49_holds")), "margin_49": float(th["margin"]),
           "bound": float("inf") if th.get("bound") is None else float(th["bound"]),
           "bound_held": "" if held is None else bool(held), "wall_seconds": wall}
    # Over every loop of the run and its first shared medium (a sweep over loops.L.replicate).
    errs = [float(x["final_error"]) for x in s.get("loops", [])]
    media = (s.get("media") or [{}])[0]
    row.update(loops=len(errs), final_error_max=max(errs), final_error_mean=sum(errs) / len(errs),
               utilization=media.get("utilization"), drops=media.get("drops"),
               queue_delay_p99=media.get("queue_delay_p99"))
    return row


def _last_error(text):
    lines = [ln.strip() for ln in (text or "").splitlines() if ln.strip()]
    errs = [ln for ln in lines if "error" in ln.lower()]
    return (errs or lines or ["no output"])[-1][:400]


def launcher():
    """tools/ncs of this tree (bin/ncs when installed)."""
    p = os.path.join(ROOT, "tools", "ncs")
    return p if os.path.exists(p) else os.path.join(ROOT, "bin", "ncs")


def run_point(task):
    """Runs one point and returns its row (a dict of column -> text). Runs on the machine of the engine: here, in
    a local job, or on a Dask worker (which imports this module from its own tree, see docs/STUDIES.md).
    task: {index, point, scenario (path), scenario_text, scenario_sha, sets, engine, loop, keep (dir or None)}."""
    t0 = time.monotonic()
    tmp = tempfile.mkdtemp(prefix="ncs-sweep-")
    try:
        scen = task["scenario"]
        same = False
        try:
            with open(scen, "rb") as f:
                same = hashlib.sha256(f.read()).hexdigest() == task["scenario_sha"]
        except OSError:
            pass
        if not same:  # another machine: the scenario as the submitter read it
            scen = os.path.join(tmp, os.path.basename(task["scenario"]))
            with open(scen, "w") as f:
                f.write(task["scenario_text"])
        out = task["keep"] or os.path.join(tmp, "run")
        if task["keep"] and os.path.isdir(out):
            shutil.rmtree(out)
        os.makedirs(out, exist_ok=True)
        sets = [x for s in task["sets"] + overrides_of(task["point"]) for x in ("--set", s)]
        if task["engine"] == "sim":
            cmd = [binary("ncs-sim"), scen, "--out", out, "--quiet"] + sets
        else:
            cmd = [PYTHON, launcher(), "run", scen, "--out", out, "--quiet", "--no-plot"] + sets
        env = dict(os.environ, NCS_NO_BUILD="1")
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                           timeout=task.get("timeout") or None)
        wall = time.monotonic() - t0
        if os.path.exists(os.path.join(out, "summary.json")):
            row = row_of_run(out, task["loop"], wall)
            if p.returncode != 0 and row["status"] == "ok":
                row.update(status="failed", reason=f"exit code {p.returncode}: {_last_error(p.stderr)}")
        else:
            row = {"status": "failed", "reason": f"exit code {p.returncode}: {_last_error(p.stderr)}",
                   "wall_seconds": wall}
        if not same:
            row["reason"] = row.get("reason", "").replace(scen, task["scenario"])
    except subprocess.TimeoutExpired:
        row = {"status": "failed", "reason": f"timed out after {task.get('timeout')} s",
               "wall_seconds": time.monotonic() - t0}
    except Exception as e:  # a point never ends the sweep: its row says why
        row = {"status": "failed", "reason": f"{type(e).__name__}: {e}", "wall_seconds": time.monotonic() - t0}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    row = {k: fmt(row.get(k)) for k in METRICS}
    row["index"] = str(task["index"])
    row.update(task["point"])
    return row


# ---------------------------------------------------------------- engines
def _local_engine(tasks, jobs):
    from concurrent.futures import ThreadPoolExecutor, as_completed
    with ThreadPoolExecutor(max_workers=jobs) as ex:  # each job is a subprocess: threads only wait
        futs = [ex.submit(run_point, t) for t in tasks]
        try:
            for f in as_completed(futs):
                yield f.result()
        except BaseException:
            for f in futs:
                f.cancel()
            raise


def _dask_engine(tasks, scheduler=None, local_workers=0):
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as e:
        raise SweepError(f"Dask is not available ({e}): install python3-distributed (tools/deps.sh)")
    cluster = None
    if scheduler is None:
        import logging
        import warnings
        warnings.filterwarnings("ignore", message="Port .* is already in use")
        logging.getLogger("distributed").setLevel(logging.ERROR)
        # processes, one thread each, on the loopback interface only, no dashboard
        cluster = LocalCluster(n_workers=local_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, silence_logs=logging.ERROR)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout=20)
        except (OSError, TimeoutError) as e:
            raise SweepError(f"--scheduler {scheduler}: cannot connect ({e})")
    try:
        futs = [client.submit(run_point, t, key=f"ncs-point-{t['index']}-{t['token']}", pure=False) for t in tasks]
        for f in as_completed(futs):
            yield f.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# ---------------------------------------------------------------- results.csv
def columns_of(paths):
    return ["index"] + list(paths) + METRICS


def read_results(path):
    if not os.path.exists(path):
        return None, {}
    with open(path, newline="") as f:
        rd = csv.DictReader(f)
        rows = {}
        for r in rd:
            if r.get("index", "").isdigit() and r.get("status") in ("ok", "failed"):
                rows[int(r["index"])] = r
        return rd.fieldnames, rows


def write_results(path, cols, rows):
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, lineterminator="\n")
        w.writeheader()
        for i in sorted(rows):
            w.writerow({c: rows[i].get(c, "") for c in cols})
    os.replace(tmp, path)


class Progress:
    """points done, failed, the time left; one line rewritten on a terminal, a line per point otherwise."""

    def __init__(self, total, already):
        self.total, self.done, self.failed, self.t0, self.new = total, already, 0, time.monotonic(), 0
        self.tty = sys.stderr.isatty()

    def step(self, row):
        self.done += 1
        self.new += 1
        self.failed += row["status"] != "ok"
        el = time.monotonic() - self.t0
        left = el / self.new * (self.total - self.done)
        w = 30
        bar = "#" * int(w * self.done / max(1, self.total))
        msg = (f"sweep [{bar:<{w}}] {self.done}/{self.total} done, {self.failed} failed, "
               f"~{left:.0f} s left")
        if self.tty:
            sys.stderr.write("\r" + msg + ("\n" if self.done == self.total else ""))
        else:
            why = f"  (point {row['index']}: {row['reason']})" if row["status"] != "ok" else ""
            sys.stderr.write(msg + why + "\n")
        sys.stderr.flush()


def points_of(grids, points_file):
    """(the swept paths, the points) from --grid specs or a --points file."""
    if points_file and grids:
        raise SweepError("--points and --grid: give one of them")
    if points_file:
        paths, points = read_points(points_file)
    elif grids:
        parsed = [parse_grid(g) for g in grids]
        paths = [p for p, _ in parsed]
        if len(set(paths)) != len(paths):
            raise SweepError("--grid: the same PATH twice")
        points = grid_points(parsed)
    else:
        raise SweepError("expected --grid PATH=VALUES (repeatable) or --points FILE.csv")
    for p in paths:
        if p in METRICS or p == "index":
            raise SweepError(f"override path '{p}' collides with a results.csv column")
    return paths, points


def finished_points(out, spec, cols, resume):
    """The rows results.csv already has (with --resume, after checking that it is the same sweep)."""
    spec_path, res_path = os.path.join(out, "sweep.json"), os.path.join(out, "results.csv")
    done = {}
    if resume:
        if os.path.exists(spec_path):
            with open(spec_path) as f:
                old = json.load(f)
            for k in ("scenario_sha256", "sets", "paths", "points", "loop"):
                if old.get(k) != spec[k]:
                    raise SweepError(f"--resume {out}: the sweep there differs ({k} changed); use another --out")
        fields, done = read_results(res_path)
        if fields is not None and fields != cols:
            raise SweepError(f"--resume {res_path}: its columns differ from this sweep's")
    elif os.path.exists(res_path):
        os.remove(res_path)
    with open(spec_path, "w") as f:
        json.dump(spec, f, indent=1)
    return done


def stream_rows(res_path, cols, gen, rows, prog):
    """Appends each row to results.csv as it arrives (an interrupted sweep keeps them)."""
    new_file = not os.path.exists(res_path)
    with open(res_path, "a", newline="") as stream:
        w = csv.DictWriter(stream, fieldnames=cols, lineterminator="\n")
        if new_file:
            w.writeheader()
        for row in gen:
            rows[int(row["index"])] = row
            w.writerow({c: row.get(c, "") for c in cols})
            stream.flush()
            prog.step(row)


def sweep(scenario, out, grids=(), points_file=None, sets=(), engine="sim", jobs=1, scheduler=None, dask_local=0,
          resume=False, loop=None, keep_runs=False, timeout=None, plot=True):
    """Runs the sweep; returns (results.csv path, rows by index)."""
    if not os.path.isfile(scenario):
        raise SweepError(f"{scenario}: no such scenario file")
    if engine not in ("sim", "emulator"):
        raise SweepError(f"--engine {engine}: expected sim or emulator")
    if jobs < 1:
        raise SweepError(f"--jobs {jobs}: expected >= 1")
    if dask_local < 0:
        raise SweepError(f"--dask-local {dask_local}: expected a number of workers >= 1")
    paths, points = points_of(grids, points_file)
    os.makedirs(out, exist_ok=True)
    with open(scenario) as f:
        text = f.read()
    sha = hashlib.sha256(text.encode()).hexdigest()
    spec = {"scenario": os.path.abspath(scenario), "scenario_sha256": sha, "sets": list(sets), "paths": paths,
            "points": points, "loop": loop}
    res_path, cols = os.path.join(out, "results.csv"), columns_of(paths)
    done = finished_points(out, spec, cols, resume)
    token = sha[:8] + hex(int(time.time() * 1000))[-6:]
    runs = os.path.join(os.path.abspath(out), "runs")
    tasks = [{"index": i, "point": p, "scenario": os.path.abspath(scenario), "scenario_text": text,
              "scenario_sha": sha, "sets": list(sets), "engine": engine, "loop": loop, "timeout": timeout,
              "keep": os.path.join(runs, f"{i:05d}") if keep_runs else None, "token": token}
             for i, p in enumerate(points) if i not in done]
    jobs = min(jobs, os.cpu_count() or 1)
    where = (f"Dask scheduler {scheduler}" if scheduler else f"local Dask cluster of {dask_local} workers"
             if dask_local else f"{jobs} local job(s)")
    log(f"sweep: {len(points)} point(s) ({len(done)} already in {res_path}), engine {engine}, {where}")
    rows = dict(done)
    if tasks:
        gen = _dask_engine(tasks, scheduler, dask_local) if (scheduler or dask_local) else _local_engine(tasks, jobs)
        stream_rows(res_path, cols, gen, rows, Progress(len(points), len(done)))
    write_results(res_path, cols, rows)
    failed = sum(1 for r in rows.values() if r["status"] != "ok")
    log(f"sweep: {res_path}: {len(rows)} row(s), {failed} failed")
    if plot:
        figures.sweep(out)
    return res_path, rows


def cmd_sweep(a):
    from .bootstrap import bootstrap
    bootstrap()
    out = a.out or os.path.join(OUT_BASE, os.path.splitext(os.path.basename(a.scenario))[0] + "-sweep")
    if a.scheduler and a.dask_local:
        log("sweep: --scheduler and --dask-local: give one of them")
        return 2
    try:
        _, rows = sweep(a.scenario, out, grids=a.grid or [], points_file=a.points, sets=a.set or [], engine=a.engine,
                        jobs=a.jobs, scheduler=a.scheduler, dask_local=a.dask_local, resume=a.resume, loop=a.loop,
                        keep_runs=a.keep_runs, timeout=a.timeout, plot=not a.no_plot)
    except SweepError as e:
        log(f"sweep: {e}")
        return 2
    except KeyboardInterrupt:
        log(f"sweep: interrupted; the finished points are in {os.path.join(out, 'results.csv')} (--resume goes on)")
        return 130
    return 1 if any(r["status"] != "ok" for r in rows.values()) else 0  # finished; 1: some points failed


def register(sub):
    """The `sweep` subcommand (called from commands.main)."""
    s = sub.add_parser("sweep", help="run a scenario over a grid of overrides (sim or emulator, local or Dask)")
    s.add_argument("scenario")
    s.add_argument("--grid", action="append", metavar="PATH=v1,v2,...|PATH=start:stop:count",
                   help="a swept override (repeatable; PATH may join several paths with '+')")
    s.add_argument("--points", metavar="FILE.csv", help="the points as CSV: a header of paths, one point a row")
    s.add_argument("--set", action="append", metavar="PATH=VALUE", help="an override for every point")
    s.add_argument("--engine", choices=("sim", "emulator"), default="sim")
    s.add_argument("--jobs", type=int, default=1, help="local parallel runs (at most the number of cores)")
    s.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="submit the points to this Dask scheduler")
    s.add_argument("--dask-local", type=int, default=0, metavar="N", help="start a local Dask cluster of N workers")
    s.add_argument("--loop", help="the loop whose metrics go into results.csv (default: the first)")
    s.add_argument("--out", help="output folder (default out/<scenario>-sweep)")
    s.add_argument("--resume", action="store_true", help="skip the points results.csv already has")
    s.add_argument("--keep-runs", action="store_true", help="keep every point's run folder in OUT/runs/NNNNN")
    s.add_argument("--timeout", type=float, help="seconds per point before it counts as failed")
    s.add_argument("--no-plot", action="store_true")
    s.set_defaults(f=cmd_sweep)
