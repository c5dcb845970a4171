"""Studies (docs/STUDIES.md): `ncs sweep` and `ncs-bounds --solve`.

- a 3 x 3 sweep of Section V (quantizer kind x delta of both quantizers) with the sim engine: one row
  per point with the documented columns, values equal to a direct ncs-sim run of the same point, the
  trends a designer expects (coarser logarithmic quantizer: fewer bits, smaller (49) margin), figures;
- the same sweep on a local Dask cluster (2 worker processes on 127.0.0.1) gives the same rows, every
  column but wall_seconds (the time a point took, which differs from run to run);
- a point with a bad override is a failed row naming the field, and the other points still run;
- --resume redoes only the points results.csv lacks;
- the emulator engine (real processes, 2 runs at a time) gives the same rows as the sim engine;
- ncs-bounds --solve delta: the margin of (49) is >= 0 at the returned delta and < 0 at 1.01 x it;
  scenarios/section5_certified.yaml satisfies (49) and its run stays within the bound.
4 s of simulated time per point.
"""
import csv
import json
import os
import subprocess
import sys
import unittest

import yaml

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

SECTION5 = t.scenario("section5.yaml")
BASE = ["clock.duration=4", "recording.transient=2",
        "loops.*.uplink.quantizer.step=0.01", "loops.*.downlink.quantizer.step=0.02",
        "loops.*.uplink.network.send_on_change=true", "loops.*.downlink.network.send_on_change=true"]
KIND = "loops.*.uplink.quantizer.kind+loops.*.downlink.quantizer.kind"
DELTA = "loops.*.uplink.quantizer.delta+loops.*.downlink.quantizer.delta"
GRID = [f"{KIND}=logarithmic,hysteresis,uniform", f"{DELTA}=0.02:0.1:3"]
METRICS = ["status", "reason", "final_error", "overshoot", "ultimate_band", "max_z_after_transient",
           "bits_per_sample_up", "bits_per_sample_down", "transmissions_up", "transmissions_down",
           "samples", "saturated_inputs", "condition_49", "margin_49", "bound", "bound_held",
           "loops", "final_error_max", "final_error_mean", "utilization", "drops", "queue_delay_p99", "wall_seconds"]


def sweep(out, grid=GRID, extra=(), sets=BASE, timeout=300, scenario=SECTION5):
    cmd = [t.PYTHON, t.LAUNCHER, "sweep", scenario, "--out", out]
    for g in grid:
        cmd += ["--grid", g]
    for s in sets:
        cmd += ["--set", s]
    p = subprocess.run(cmd + list(extra), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=t.env(),
                       timeout=timeout)
    return p


def rows_of(out):
    with open(os.path.join(out, "results.csv"), newline="") as f:
        rd = csv.DictReader(f)
        return rd.fieldnames, list(rd)


def describe(p):
    return f"exit {p.returncode}\n--- stderr ---\n{p.stderr[-4000:]}\n--- stdout ---\n{p.stdout[-2000:]}"


def without_timing(rows):
    return [{k: v for k, v in r.items() if k != "wall_seconds"} for r in rows]


class Sweep(t.RunTestCase):
    SCRATCH = "sweep"

    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        cls.local = cls.scratch.sub("local")
        cls.local_run = sweep(cls.local, extra=["--jobs", "2"])

    def test_1_sim_grid_rows_columns_and_figures(self):
        p = self.local_run
        self.assertEqual(p.returncode, 0, describe(p))
        cols, rows = rows_of(self.local)
        self.assertEqual(cols, ["index", KIND, DELTA] + METRICS)
        self.assertEqual([r["index"] for r in rows], [str(i) for i in range(9)])
        self.assertEqual([(r[KIND], r[DELTA]) for r in rows],
                         [(k, d) for k in ("logarithmic", "hysteresis", "uniform") for d in ("0.02", "0.06", "0.1")])
        for r in rows:
            self.assertEqual(r["status"], "ok", r)
            self.assertEqual(r["samples"], "401")
            for c in ("final_error", "ultimate_band", "max_z_after_transient"):
                self.assertTrue(0.0 <= float(r[c]) < 1.0, (c, r))
            # Quantized symbols: far fewer bits than the raw doubles (64 per component: 2 up, 1 down).
            self.assertTrue(0.0 < float(r["bits_per_sample_up"]) < 0.5 * 128, r)
            self.assertTrue(0.0 < float(r["bits_per_sample_down"]) < 0.5 * 64, r)
            self.assertLessEqual(int(r["transmissions_up"]), 401)
        log = [r for r in rows if r[KIND] == "logarithmic"]
        # A coarser logarithmic quantizer sends fewer bits per sample and leaves less margin in (49).
        bits = [float(r["bits_per_sample_up"]) + float(r["bits_per_sample_down"]) for r in log]
        self.assertGreater(bits[0], bits[2], log)
        margins = [float(r["margin_49"]) for r in log]
        self.assertGreater(margins[0], margins[1])
        self.assertGreater(margins[1], margins[2])
        self.assertAlmostEqual(margins[1], -0.443092, delta=1e-5)  # the printed Section V design (delta = 0.06)
        self.assertEqual(log[1]["condition_49"], "false")
        # The uniform quantizer has no relative error (delta = 0): its margin is c_min whatever delta says.
        for r in rows[6:]:
            self.assertAlmostEqual(float(r["margin_49"]), 0.9, delta=1e-12)
            self.assertEqual(r["condition_49"], "true")
        # A row is the point's own run: the same point with ncs-sim directly gives the same summary.
        direct = self.scratch.sub("direct")
        sets = BASE + [f"{p}=hysteresis" for p in KIND.split("+")] + [f"{p}=0.06" for p in DELTA.split("+")]
        s = t.run_sim(SECTION5, direct, sets)
        self.assertEqual(s.returncode, 0, s.describe())
        L = s.summary()["loops"][0]
        r = rows[4]
        self.assertEqual(float(r["final_error"]), float("%.10g" % L["final_error"]))
        self.assertEqual(float(r["max_z_after_transient"]), float("%.10g" % L["max_z_after_transient"]))
        self.assertEqual(int(r["transmissions_up"]), L["uplink"]["transmissions"])
        self.assertEqual(int(r["transmissions_down"]), L["downlink"]["transmissions"])
        st = t.load(direct, "qbot", "state")
        band = max(abs(x - 1.0) for tt, x in zip(st.col("t"), st.col("x1")) if tt >= 3.0 - 1e-9)
        self.assertAlmostEqual(float(r["ultimate_band"]), band, delta=1e-9 * max(1.0, band))
        # Figures: every metric, the trade-off and the bound against the measurement.
        figs = os.path.join(self.local, "figures")
        for name in ("metric_ultimate_band.png", "metric_bits_per_sample_up.png", "metric_margin_49.png",
                     "tradeoff.png", "bound.png"):
            path = os.path.join(figs, name)
            self.assertTrue(os.path.exists(path), f"missing {path}: {os.listdir(figs) if os.path.isdir(figs) else []}")
            with open(path, "rb") as f:
                self.assertEqual(f.read(8), b"\x89PNG\r\n\x1a\n")
            self.assertGreater(os.path.getsize(path), 5000)

    def test_2_local_dask_cluster_gives_the_same_rows(self):
        self.assertEqual(self.local_run.returncode, 0, describe(self.local_run))
        out = self.scratch.sub("dask")
        p = sweep(out, extra=["--dask-local", "2", "--no-plot"])
        self.assertEqual(p.returncode, 0, describe(p))
        self.assertIn("local Dask cluster of 2 workers", p.stderr)
        cols_l, local = rows_of(self.local)
        cols_d, dask = rows_of(out)
        self.assertEqual(cols_l, cols_d)
        self.assertEqual(len(dask), 9)
        self.assertEqual(without_timing(local), without_timing(dask))
        # wall_seconds is present in both (and differs, as a time does).
        self.assertTrue(all(float(r["wall_seconds"]) > 0 for r in dask))

    def test_5_emulator_engine_gives_the_same_rows_as_sim(self):
        # Real processes over DDS, two runs at a time on their own domains: lockstep equals ncs-sim, so the rows do.
        grid = [f"{DELTA}=0.02,0.06"]
        emu, sim = self.scratch.sub("emulator"), self.scratch.sub("sim2")
        p = sweep(emu, grid=grid, extra=["--engine", "emulator", "--jobs", "2", "--no-plot"])
        self.assertEqual(p.returncode, 0, describe(p))
        q = sweep(sim, grid=grid, extra=["--no-plot"])
        self.assertEqual(q.returncode, 0, describe(q))
        _, a = rows_of(emu)
        _, b = rows_of(sim)
        self.assertEqual(len(a), 2)
        self.assertEqual(without_timing(a), without_timing(b))

    def test_6_number_of_loops_is_a_sweep_path(self):
        """loops.0.replicate is swept like any path (the former media-sweep): each row counts the
        run's loops, and its error and medium figures are those of ncs-sim on the file with that
        many copies written out by hand."""
        bus = t.scenario("shared_bus.yaml")
        out = self.scratch.sub("replicate")
        p = sweep(out, grid=["loops.0.replicate=1,3"], sets=["clock.duration=1"], extra=["--no-plot"], scenario=bus)
        self.assertEqual(p.returncode, 0, describe(p))
        _, rows = rows_of(out)
        self.assertEqual([r["loops"] for r in rows], ["1", "3"])
        self.assertLess(float(rows[0]["utilization"]), float(rows[1]["utilization"]))
        with open(bus) as f:
            doc = yaml.safe_load(f)
        doc["loops"][0]["replicate"] = 3
        doc.pop("variants", None)
        os.makedirs(self.scratch.sub("by-hand"), exist_ok=True)
        three = os.path.join(self.scratch.sub("by-hand"), "three.yaml")
        with open(three, "w") as f:
            yaml.safe_dump(doc, f, sort_keys=False)
        ref = self.scratch.sub("by-hand-run")
        r = t.run_sim(three, ref, ["clock.duration=1"])
        self.assertEqual(r.returncode, 0, r.describe())
        with open(os.path.join(ref, "summary.json")) as f:
            s = json.load(f)
        errs = [float(x["final_error"]) for x in s["loops"]]
        self.assertEqual(float(rows[1]["final_error_max"]), float("%.10g" % max(errs)))
        self.assertEqual(float(rows[1]["utilization"]), float("%.10g" % s["media"][0]["utilization"]))

    def test_3_bad_override_is_a_failed_row_and_the_sweep_goes_on(self):
        out = self.scratch.sub("bad")
        p = sweep(out, grid=["loops.*.uplink.quantizer.delta=0.05,1.5,0.1"])
        self.assertEqual(p.returncode, 1, describe(p))  # finished, with a failed point
        _, rows = rows_of(out)
        self.assertEqual([r["status"] for r in rows], ["ok", "failed", "ok"])
        self.assertIn("delta", rows[1]["reason"])
        self.assertIn("1.5", rows[1]["reason"])
        self.assertIn("1 failed", p.stderr)
        # A bad sweep option is refused before anything runs.
        q = sweep(self.scratch.sub("bad2"), grid=["loops.*.uplink.quantizer.delta"])
        self.assertEqual(q.returncode, 2, describe(q))
        self.assertIn("expected PATH=v1,v2,... or PATH=start:stop:count", q.stderr)

    def test_4_resume_skips_finished_points(self):
        out = self.scratch.sub("resume")
        grid = ["loops.*.controller.gamma=0.05,0.1,0.2"]
        p = sweep(out, grid=grid, extra=["--no-plot"])
        self.assertEqual(p.returncode, 0, describe(p))
        _, full = rows_of(out)
        # An interrupted sweep: results.csv has only some of the rows (as they streamed in).
        with open(os.path.join(out, "results.csv")) as f:
            lines = f.read().splitlines()
        with open(os.path.join(out, "results.csv"), "w") as f:
            f.write("\n".join([lines[0], lines[1], lines[3]]) + "\n")
        p = sweep(out, grid=grid, extra=["--resume", "--keep-runs", "--no-plot"])
        self.assertEqual(p.returncode, 0, describe(p))
        self.assertIn("(2 already in", p.stderr)
        self.assertEqual(sorted(os.listdir(os.path.join(out, "runs"))), ["00001"])  # only the missing point ran
        _, resumed = rows_of(out)
        self.assertEqual(resumed[0], full[0])  # the finished rows are kept as they were, wall time included
        self.assertEqual(resumed[2], full[2])
        self.assertEqual(without_timing(resumed), without_timing(full))
        # --resume with another grid is refused.
        q = sweep(out, grid=["loops.*.controller.gamma=0.05,0.1"], extra=["--resume", "--no-plot"])
        self.assertEqual(q.returncode, 2, describe(q))
        self.assertIn("differs", q.stderr)


class SolveDelta(unittest.TestCase):
    def bounds(self, *args):
        return subprocess.run([os.path.join(t.BIN, "ncs-bounds"), SECTION5] + list(args), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=t.env(), timeout=120)

    def margin_at(self, delta, tmp):
        j = os.path.join(tmp, "m.json")
        p = self.bounds("--set", f"loops.*.uplink.quantizer.delta={delta!r}",
                        "--set", f"loops.*.downlink.quantizer.delta={delta!r}", "--json", j)
        self.assertEqual(p.returncode, 0, p.stderr)
        with open(j) as f:
            return json.load(f)["loops"]["qbot"]

    def test_solve_delta_section5(self):
        import tempfile
        with tempfile.TemporaryDirectory(prefix="ncs-integ-solve-") as tmp:
            j = os.path.join(tmp, "solve.json")
            p = self.bounds("--solve", "delta", "--json", j)
            self.assertEqual(p.returncode, 0, p.stderr)
            self.assertIn("delta* =", p.stdout)
            with open(j) as f:
                sol = json.load(f)["loops"]["qbot"]["solve"]
            self.assertTrue(sol["found"])
            d = sol["value"]
            print(f"\n  Section V: delta* = {d!r}, ladder {sol['ladder']}", file=sys.stderr)
            self.assertTrue(0.0 < d < 0.06, d)
            at = self.margin_at(d, tmp)
            self.assertGreaterEqual(at["margin"], 0.0)
            self.assertTrue(at["condition_holds"])
            above = self.margin_at(1.01 * d, tmp)
            self.assertLess(above["margin"], 0.0)
            self.assertFalse(above["condition_holds"])
            half = self.margin_at(0.5 * d, tmp)
            self.assertAlmostEqual(half["bound"], sol["ladder"][1]["bound"], delta=1e-9 * half["bound"])
            q = self.bounds("--solve", "c")
            self.assertEqual(q.returncode, 0, q.stderr)
            self.assertIn("common gain scale", q.stdout)
            r = self.bounds("--solve", "gamma")
            self.assertNotEqual(r.returncode, 0)
            self.assertIn("--solve", r.stderr)


    def test_certified_scenario_stays_within_its_bound(self):
        # scenarios/section5_certified.yaml: (49) holds, and the full 20 s run keeps max ||z|| after the transient
        # within the bound, with |x2| inside the region where L_phi was estimated.
        with _scratch("certified") as out:
            s = t.run_sim(t.scenario("section5_certified.yaml"), out)
            self.assertEqual(s.returncode, 0, s.describe())
            L = s.summary()["loops"][0]
            th = L["theorem1"]
            print(f"\n  certified: max ||z|| {L['max_z_after_transient']:.4f}, bound {th['bound']:.4f}, "
                  f"margin {th['margin']:.4f}", file=sys.stderr)
            self.assertTrue(th["condition_49_holds"])
            self.assertTrue(th["held"])
            self.assertLess(L["max_z_after_transient"], th["bound"])
            self.assertLessEqual(max(abs(v) for v in t.load(out, "qbot", "state").col("x2")), 1.0)


class _scratch:
    def __init__(self, name):
        self.s = t.Scratch(name)

    def __enter__(self):
        return self.s.path

    def __exit__(self, *exc):
        self.s.cleanup()


if __name__ == "__main__":
    unittest.main(verbosity=2)
