"""Several loops on one DDS domain (scenarios/multiloop.yaml: fast0, fast1 from rest to x_s = 1,
back0, back1 from x = 1.5 to x_s = -0.5; copies differ by their noise and loss seeds), in lockstep:

  - per-loop layout (one process per unit per loop, 24 units + recorder): every loop converges to
    its own set point and equals ncs-sim of the same scenario sample for sample (no cross-talk);
  - per-role layout (one process per role serving all four loops): the same records as per-loop;
  - two launchers started at once with different out dirs: both succeed on different domains and
    each equals its own reference (the second run has other set points, so a shared domain or a
    mixed-up sample would show).
5 s of simulated time at T = 10 ms.
"""
import os
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

SCENARIO = t.scenario("multiloop.yaml")
TOL = 1e-9
BASE = ["clock.duration=5"]
LOOPS = {"fast0": 1.0, "fast1": 1.0, "back0": -0.5, "back1": -0.5}
# Second concurrent run: other set points (and start points) for every loop.
OTHER = ["loops.fast0.controller.setpoint=0.25", "loops.fast1.controller.setpoint=0.75",
         "loops.back0.controller.setpoint=0.5", "loops.back1.controller.setpoint=-1.0"]
# Convergence: the uplink quantizer (delta = 0.02) lets the controller see x1 only to within
# 2 % of |x1| (plus the 1 mm noise), so the loop can settle anywhere in about +-0.02 of x_s;
# ncs-sim ends within 0.004 at 5 s. 0.03 is that band plus margin, and 50x smaller than the
# distance between the two groups' set points (1.5), so a loop following another's set point fails.
FINAL_ERROR = 0.03


class MultiLoop(t.RunTestCase):
    SCRATCH = "multiloop"

    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        cls.sim = cls.scratch.sub("sim")
        r = t.run_sim(SCENARIO, cls.sim, BASE)
        assert r.returncode == 0, r.describe()

    def check_equal(self, run_dir, ref_dir, what):
        c = t.compare_runs(run_dir, ref_dir)
        print(f"\n  {what}: {c}", file=sys.stderr)
        self.assertFalse(c.problems, f"{what}: {c}")
        self.assertLessEqual(c.max_diff, TOL, f"{what}: {c}")

    def test_per_loop_layout(self):
        out = self.scratch.sub("per-loop")
        r = t.run_launcher(SCENARIO, out, BASE)
        self.assertEqual(r.returncode, 0, r.describe())
        self.assertRegex(r.stderr, r"4 loop\(s\)")
        self.assertEqual(t.loops_of(out), sorted(LOOPS))
        s = r.summary()
        for name, xs in LOOPS.items():
            l = t.loop_summary(s, name)
            self.assertEqual(l["samples"], 501, name)
            self.assertLess(l["final_error"], FINAL_ERROR, f"{name} did not settle at its set point {xs}")
            self.assertAlmostEqual(t.load(out, name, "state").last("x1"), xs, delta=FINAL_ERROR)
            # Every loop had its own six units.
            self.assertEqual(len({p["pid"] for p in l["processes"].values()}), 6, name)
        self.check_equal(out, self.sim, "per-loop vs ncs-sim")
        # The copies of a group are distinguishable (own noise and loss draws), so a sample of
        # fast1 delivered to fast0 would not go unnoticed.
        a, b = t.load(out, "fast0", "measurement"), t.load(out, "fast1", "measurement")
        self.assertGreater(max(abs(x - y) for x, y in zip(a.col("y1"), b.col("y1"))), 1e-4)
        self.assertNotEqual(t.load(out, "fast0", "measurement_q").col("flags"),
                            t.load(out, "fast1", "measurement_q").col("flags"))

    def test_per_role_layout(self):
        out = self.scratch.sub("per-role")
        r = t.run_launcher(SCENARIO, out, BASE + ["dds.layout=per-role"])
        self.assertEqual(r.returncode, 0, r.describe())
        self.assertEqual(sorted(os.listdir(os.path.join(out, "logs"))),
                         sorted(f"{role}.log" for role in ("plant", "sensor", "uplink", "controller", "downlink",
                                                           "actuator", "recorder")))
        s = r.summary()
        # One process per role: the same pid serves the role in every loop.
        for role in ("plant", "sensor", "uplink", "controller", "downlink", "actuator"):
            self.assertEqual(len({t.loop_summary(s, n)["processes"][role]["pid"] for n in LOOPS}), 1, role)
        self.check_equal(out, self.sim, "per-role vs ncs-sim")

    def test_two_launchers_at_once(self):
        a_out, b_out = self.scratch.sub("conc-a"), self.scratch.sub("conc-b")
        b_sim = self.scratch.sub("conc-b-sim")
        sb = t.run_sim(SCENARIO, b_sim, BASE + OTHER)
        self.assertEqual(sb.returncode, 0, sb.describe())
        # per-role keeps the two concurrent runs at 7 processes each on this 2-core host.
        pa = t.start_launcher(SCENARIO, a_out, BASE + ["dds.layout=per-role"])
        pb = t.start_launcher(SCENARIO, b_out, BASE + OTHER + ["dds.layout=per-role"])
        ra, rb = t.finish_launcher(pa), t.finish_launcher(pb)
        self.assertEqual(ra.returncode, 0, ra.describe())
        self.assertEqual(rb.returncode, 0, rb.describe())
        self.assertIsNotNone(ra.domain, ra.stderr)
        self.assertIsNotNone(rb.domain, rb.stderr)
        print(f"\n  concurrent runs on domains {ra.domain} and {rb.domain}", file=sys.stderr)
        self.assertNotEqual(ra.domain, rb.domain)
        self.check_equal(a_out, self.sim, "concurrent run A vs its ncs-sim")
        self.check_equal(b_out, b_sim, "concurrent run B vs its ncs-sim")
        # B really ran its own set points.
        for spec in OTHER:
            name, xs = spec.split(".")[1], float(spec.split("=")[1])
            self.assertLess(abs(t.loop_summary(rb.summary(), name)["final_x1"] - xs), FINAL_ERROR, name)


if __name__ == "__main__":
    unittest.main(verbosity=2)
