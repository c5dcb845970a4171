"""A lockstep run over DDS (one process per unit of Fig. 1) equals the in-process reference
run (ncs-sim) sample for sample: same number of rows in every recorded signal and
max |difference| <= 1e-9 in every column except the wall-clock stamps (*_ns).

Covered: Section V Case I (no quantization), Case II (scenarios/section5.yaml, logarithmic
quantizers), the third-order plant with r = 2 (scenarios/third_order.yaml), the lossy and
delayed channel (scenarios/section5_lossy.yaml: proves the channel model - loss draws, delay
in whole periods, hold-last-value - is the same in both) and the latched hysteresis
quantizers with send-on-change (scenarios/section5_hysteresis.yaml), and Case II under the
middleware configurations of the benchmark's study (reliable readers, a WaitSet thread, a worker
thread with a fixed preallocated history).
5 s of simulated time at T = 10 ms each (501 samples per signal).
"""
import math
import os
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

TOL = 1e-9
DURATION = "clock.duration=5"
CASE1 = ["loops.*.uplink.quantizer.kind=none", "loops.*.downlink.quantizer.kind=none"]


class LockstepEqualsReference(t.RunTestCase):
    SCRATCH = "lockstep"

    def run_both(self, name, scenario_file, sets):
        sets = [DURATION] + list(sets)
        dds_dir, sim_dir = self.scratch.sub(name + "-dds"), self.scratch.sub(name + "-sim")
        r = t.run_launcher(t.scenario(scenario_file), dds_dir, sets)
        self.assertEqual(r.returncode, 0, "launcher failed:\n" + r.describe())
        s = t.run_sim(t.scenario(scenario_file), sim_dir, sets)
        self.assertEqual(s.returncode, 0, "ncs-sim failed:\n" + s.describe())
        c = t.compare_runs(dds_dir, sim_dir)
        print(f"\n  {name}: {c} (launcher {r.seconds:.1f} s)", file=sys.stderr)
        self.assertFalse(c.problems, f"{name}: records differ in structure: {c}")
        self.assertLessEqual(c.max_diff, TOL, f"{name}: lockstep DDS run differs from ncs-sim: {c}")
        # 5 s at 10 ms: samples 0..500 of every signal.
        for loop in t.loops_of(sim_dir):
            self.assertEqual(len(t.load(dds_dir, loop, "state")), 501)
            self.assertEqual(len(t.load(dds_dir, loop, "input")), 501)
        return dds_dir, sim_dir, r

    def test_case1_no_quantization(self):
        dds_dir, _, r = self.run_both("case1", "section5.yaml", CASE1)
        # Case I really is unquantized: the controller saw the plant's state exactly.
        state, mq = t.load(dds_dir, "qbot", "state"), t.load(dds_dir, "qbot", "measurement_q")
        self.assertEqual(state.col("x1"), mq.col("xq1"))
        self.assertEqual(r.summary()["loops"][0]["uplink"]["bits_ratio"], 1.0)

    def test_case2_logarithmic(self):
        dds_dir, _, r = self.run_both("case2", "section5.yaml", [])
        # Case II really quantizes: every transmitted x1 is 0 or a level +-y_i of (2).
        rho = (1 - 0.06) / (1 + 0.06)
        for xq in t.load(dds_dir, "qbot", "measurement_q").col("xq1"):
            if xq != 0.0:
                i = round(1 + math.log(abs(xq) / 0.04, 1 / rho))
                self.assertAlmostEqual(abs(xq), 0.04 * rho ** (1 - i), delta=1e-12)
        self.assertLess(r.summary()["loops"][0]["uplink"]["bits_ratio"], 0.5)
        # The comparison is sensitive: a reference with theta off by 1e-6 no longer matches.
        off = self.scratch.sub("case2-sim-theta-off")
        s = t.run_sim(t.scenario("section5.yaml"), off, [DURATION, "loops.*.plant.theta=[0.100001]"])
        self.assertEqual(s.returncode, 0, s.describe())
        c = t.compare_runs(dds_dir, off)
        self.assertGreater(c.max_diff, TOL, f"a perturbed reference went unnoticed: {c}")

    def test_middleware_configurations(self):
        # The lockstep default reads best-effort (dds.lockstep_control: auto on loopback); the
        # other configurations of the benchmark's study give the same records.
        for name, sets in (("reliable", ["dds.lockstep_control=reliable"]),
                           ("waitset", ["dds.dispatch=waitset"]),
                           ("worker", ["dds.dispatch=worker", "dds.history_memory=preallocated"])):
            self.run_both("cfg-" + name, "section5.yaml", sets)

    def test_third_order(self):
        dds_dir, _, r = self.run_both("third", "third_order.yaml", [])
        tel = t.load(dds_dir, "third", "telemetry")
        self.assertIn("theta_hat2", tel.header)  # r = 2 parameters estimated
        self.assertIn("x3", t.load(dds_dir, "third", "state").header)

    def test_lossy_delayed_channel(self):
        dds_dir, _, r = self.run_both("lossy", "section5_lossy.yaml", [])
        loop = r.summary()["loops"][0]
        # The channel model acted: packets were lost and values held, in both directions.
        for direction in ("uplink", "downlink"):
            self.assertGreater(loop[direction]["drops"], 0, direction)
            self.assertGreater(loop[direction]["holds"], loop[direction]["drops"], direction)
        # Delay of 20 ms plus jitter: no sample is delivered before 2 periods.
        mq = t.load(dds_dir, "qbot", "measurement_q")
        for k, src in zip(mq.col("k"), mq.col("source_k")):
            if src > 0:
                self.assertGreaterEqual(k - src, 2)

    def test_hysteresis_latched(self):
        dds_dir, _, r = self.run_both("hysteresis", "section5_hysteresis.yaml", [])
        latched = t.loop_summary(r.summary(), "qbot")
        # send-on-change: held samples are those whose symbol did not change.
        mq = t.load(dds_dir, "qbot", "measurement_q")
        self.assertEqual(sum(1 for f in mq.col("flags") if int(f) & 1), latched["uplink"]["transmissions"])
        # The latched hysteresis transmits less than the literal direction-dependent table.
        literal_dir = self.scratch.sub("hysteresis-literal-sim")
        s = t.run_sim(t.scenario("section5_hysteresis.yaml"), literal_dir,
                      [DURATION, "loops.*.uplink.quantizer.latch=false", "loops.*.downlink.quantizer.latch=false"])
        self.assertEqual(s.returncode, 0, s.describe())
        literal = t.loop_summary(s.summary(), "qbot")
        for direction in ("uplink", "downlink"):
            print(f"  {direction} transmissions: latched {latched[direction]['transmissions']}, "
                  f"literal {literal[direction]['transmissions']} of {latched[direction]['samples']}", file=sys.stderr)
            self.assertLess(latched[direction]["transmissions"], literal[direction]["transmissions"], direction)
            self.assertLess(latched[direction]["transmissions"], 0.5 * latched[direction]["samples"], direction)


if __name__ == "__main__":
    unittest.main(verbosity=2)
