"""Timing fidelity in real time (docs/TOPICS.md, "Timing"): Section V Case I at 100 Hz with a
2 ms delay on each channel (scenarios/section5_realtime.yaml).

What is checked, from the recorded rows themselves (every row carries its intended time):
- anchoring: the downlink delivers each sample at its intended time, so its lateness does not
  contain the controller's (the hops before it are absorbed). Without anchoring the downlink's
  lateness of sample k is, by construction, the controller's lateness of k plus the hop between
  them: never smaller. The test runs both and asserts the check passes anchored and FAILS with
  `clock.anchoring: false` (the check's negative control).
- the last hop: the downlink publishes clock.delivery_lead before the delivery and the actuator
  holds the command until then (its intended time is the downlink's plus the lead, exactly), so the
  hop between them is absorbed too; without anchoring there is no lead and the same check fails
  (its negative control);
- no sample is ever published or applied before its intended time, and the realised
  sensor-to-actuator latency is never shorter than the configured delays;
- summary.json's timing block equals what this file computes from the CSV rows (lateness
  percentiles and late samples, per signal), and the verdict follows the tolerance: a tiny
  `clock.timing_tolerance` marks the run degraded with a reason that names the signal, and the
  launcher's table says so (negative control of the verdict);
- the records are complete in real time: every topic's file has every k from its first to its
  last row (the units write their own rows; no observer can lose any).
"""
import json
import os
import re
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

SCENARIO = t.scenario("section5_realtime.yaml")
PERIOD, DURATION, DELAY = 0.01, 4.0, 0.002
SETS = [f"clock.duration={DURATION}", f"loops.*.uplink.network.delay={DELAY}",
        f"loops.*.downlink.network.delay={DELAY}"]
TIMED = ("measurement", "measurement_q", "command", "command_q", "input")


def rows(out, signal):
    """Rows of a signal as dicts of ints/floats, keyed by column name."""
    tab = t.load(out, "qbot", signal)
    return [dict(zip(tab.header, r)) for r in tab.rows]


def lateness_us(out, signal):
    """send_ns - intended_ns [us] of every row that has an intended time, by k."""
    return {int(r["k"]): (r["send_ns"] - r["intended_ns"]) * 1e-3 for r in rows(out, signal) if r["intended_ns"] > 0}


def percentile(values, p):
    """The linear-interpolation percentile (numpy's default), without numpy."""
    v = sorted(values)
    rank = p / 100.0 * (len(v) - 1)
    lo = int(rank)
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (v[hi] - v[lo]) * (rank - lo)


def by_k(out, signal):
    return {int(r["k"]): r for r in rows(out, signal) if r["intended_ns"] > 0}


def absorbs_last_hop(out, upstream, consumer):
    """The fraction of samples whose consumer's lateness is below the hop from the channel's
    publication to the consumer's action on the same sample: 0 exactly when the consumer acts at
    arrival (no lead: its lateness is the channel's plus that hop)."""
    up, c = by_k(out, upstream), by_k(out, consumer)
    ks = sorted(set(up) & set(c))
    below = sum(1 for k in ks if c[k]["send_ns"] - c[k]["intended_ns"] < c[k]["send_ns"] - up[k]["send_ns"])
    return below / max(1, len(ks)), len(ks)


def downlink_absorbs(out):
    """The fraction of samples whose downlink lateness is below the controller's lateness of the
    same sample: 0 exactly when the downlink's delay counts from the arrival (not anchored)."""
    cmd, cq = lateness_us(out, "command"), lateness_us(out, "command_q")
    ks = sorted(set(cmd) & set(cq))
    return sum(1 for k in ks if cq[k] < cmd[k]) / max(1, len(ks)), len(ks)


class Timing(t.RunTestCase):
    SCRATCH = "timing"
    EXCLUSIVE = True

    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        cls.anchored = cls.scratch.sub("anchored")
        cls.r_anchored = t.run_launcher(SCENARIO, cls.anchored, SETS)
        cls.free = cls.scratch.sub("free")
        cls.r_free = t.run_launcher(SCENARIO, cls.free, SETS + ["clock.anchoring=false"])
        # A tolerance of 1 us (no delays): nearly every sample is late by it.
        cls.r_tight = t.run_launcher(SCENARIO, cls.scratch.sub("tight"), SETS[:1] + ["clock.timing_tolerance=1e-6"])
        cls.r_tight_free = t.run_launcher(SCENARIO, cls.scratch.sub("tight-free"),
                                          SETS[:1] + ["clock.timing_tolerance=1e-6", "clock.anchoring=false"])

    def test_runs_succeed(self):
        for r in (self.r_anchored, self.r_free):
            self.assertEqual(r.returncode, 0, r.describe())

    def test_anchoring_absorbs_the_hops_and_the_check_fails_without_it(self):
        frac, n = downlink_absorbs(self.anchored)
        frac_free, n_free = downlink_absorbs(self.free)
        print(f"\n  downlink lateness below the controller's: anchored {frac:.2f} of {n}, "
              f"not anchored {frac_free:.2f} of {n_free}", file=sys.stderr)
        self.assertGreater(n, 300)
        self.assertGreater(n_free, 300)
        # Not anchored, the downlink's lateness contains the controller's plus a hop: the check
        # must fail there (its negative control), and pass anchored.
        self.assertEqual(frac_free, 0.0, "without anchoring the downlink's lateness cannot be below the controller's")
        self.assertGreater(frac, 0.25, "anchored, the downlink's lateness must not contain the hops before it")

    def test_consumers_hold_until_the_delivery_and_the_check_fails_without_a_lead(self):
        """Each channel publishes clock.delivery_lead (default 1 ms, at most its 2 ms delay) before
        the delivery and its consumer acts then: the actuator's input is intended at the downlink's
        intended publication plus the lead, exactly, the controller's command at the uplink's plus
        the lead plus its computation, and the hop between them is absorbed. Without anchoring there
        is no lead and the check must fail (its negative control)."""
        for r, lead_us in ((self.r_anchored, 1000.0), (self.r_free, 0.0)):
            loop = t.loop_summary(r.summary(), "qbot")
            self.assertEqual(loop["uplink"]["timing"]["lead_us"], lead_us)
            self.assertEqual(loop["downlink"]["timing"]["lead_us"], lead_us)
        for out, lead_ns in ((self.anchored, 1000000), (self.free, 0)):
            mq, cmd = by_k(out, "measurement_q"), by_k(out, "command")
            cq, inp = by_k(out, "command_q"), by_k(out, "input")
            ks = sorted(set(cq) & set(inp))
            self.assertGreater(len(ks), 300)
            off = [k for k in ks if inp[k]["intended_ns"] != cq[k]["intended_ns"] + lead_ns]
            self.assertEqual(off, [], f"{out}: input intended is not command_q intended + {lead_ns} ns at k = {off[:5]}")
            tel = by_k(out, "telemetry")
            ks = sorted(set(mq) & set(cmd) & set(tel))
            self.assertGreater(len(ks), 300)
            # + the computation, exactly the one the controller reports (telemetry step_ns, >= 0;
            # not a wall-clock bound: a preempted law takes longer, once over 1 ms in CI)
            off = [k for k in ks if cmd[k]["intended_ns"] - mq[k]["intended_ns"] - lead_ns != tel[k]["step_ns"]
                   or tel[k]["step_ns"] < 0]
            self.assertEqual(off, [], f"{out}: command intended is not measurement_q intended + {lead_ns} ns "
                                      f"+ the computation at k = {off[:5]}")
        for upstream, consumer in (("command_q", "input"), ("measurement_q", "command")):
            frac, n = absorbs_last_hop(self.anchored, upstream, consumer)
            frac_free, n_free = absorbs_last_hop(self.free, upstream, consumer)
            print(f"\n  {consumer} lateness below the hop from {upstream}: with the lead {frac:.2f} of {n}, "
                  f"without {frac_free:.2f} of {n_free}", file=sys.stderr)
            self.assertGreater(frac, 0.9, f"with the lead the hop from {upstream} to {consumer} must be absorbed")
        # Exact for the actuator (its input is intended at the delivery itself; the controller's
        # command adds its computation, which a late uplink may exceed): without the lead the input's
        # lateness is the downlink's plus the hop, never below it.
        self.assertEqual(absorbs_last_hop(self.free, "command_q", "input")[0], 0.0,
                         "without a lead the input's lateness cannot be below the last hop")

    def test_never_early_never_shorter_than_configured(self):
        for out in (self.anchored, self.free):
            for sig in ("measurement_q", "command", "command_q", "input"):  # command, input: the holds
                early = [k for k, v in lateness_us(out, sig).items() if v < 0]
                self.assertEqual(early, [], f"{out}: {sig} published before its intended time at k = {early[:5]}")
            short = [int(r["k"]) for r in rows(out, "input")
                     if r["sensor_ns"] > 0 and r["send_ns"] - r["sensor_ns"] < 2 * DELAY * 1e9]
            self.assertEqual(short, [], f"{out}: input applied sooner than the configured 4 ms at k = {short[:5]}")

    def test_summary_timing_equals_the_rows(self):
        s = self.r_anchored.summary()
        loop = t.loop_summary(s, "qbot")
        tim = loop["timing"]
        tol = tim["tolerance_us"]
        self.assertAlmostEqual(tol, 0.1 * PERIOD * 1e6)  # the default: a tenth of the period
        self.assertTrue(tim["anchoring"])
        for sig in TIMED:
            lat = list(lateness_us(self.anchored, sig).values())
            got = tim["signals"][sig]
            self.assertEqual(got["samples"], len(lat), sig)
            self.assertEqual(got["late_samples"], sum(1 for v in lat if v > tol), sig)
            for p, key in ((50, "lateness_p50_us"), (99, "lateness_p99_us")):
                # 400 bins per decade: 0.6 % wide (and values below 1 ns share the lowest bin).
                self.assertLess(abs(got[key] - percentile(lat, p)), 0.01 * abs(percentile(lat, p)) + 0.01, (sig, key))
            self.assertAlmostEqual(got["lateness_max_us"], max(lat), places=2)
        self.assertEqual(tim["lateness_p99_us"], tim["signals"]["input"]["lateness_p99_us"])
        # Anchored, the measurement's lateness (the hop from the plant) is absorbed by the uplink: not judged.
        self.assertEqual([sig for sig in TIMED if not tim["signals"][sig]["judged"]], ["measurement"])
        degraded = any(100 * tim["signals"][sig]["late_samples"] > tim["signals"][sig]["samples"]
                       for sig in TIMED if tim["signals"][sig]["judged"])
        self.assertEqual(tim["verdict"], "degraded" if degraded else "ok", json.dumps(tim, indent=1))
        self.assertEqual(s["timing"]["verdict"], tim["verdict"])
        # The channels: their deliveries' figures and the packets whose hops outlasted the delay.
        for d, sig in (("uplink", "measurement_q"), ("downlink", "command_q")):
            self.assertEqual(loop[d]["timing"]["samples"], tim["signals"][sig]["samples"])
            self.assertIn("late_hops", loop[d]["timing"])
        # Deadline misses are the late samples the units counted themselves (same tolerance).
        procs = loop["processes"]
        self.assertEqual(loop["deadline_misses"], sum(p["deadline_misses"] for p in procs.values()))
        cq_late = tim["signals"]["command_q"]["late_samples"]
        self.assertLessEqual(abs(procs["downlink"]["deadline_misses"] - cq_late), 2 + cq_late // 100,
                             "the downlink's own count of late deliveries disagrees with its rows")
        print(f"\n  anchored: input lateness p50 {tim['lateness_p50_us']:.0f} us, p99 {tim['lateness_p99_us']:.0f} us, "
              f"max {tim['lateness_max_us']:.0f} us, late {tim['late_samples']}; verdict {tim['verdict']}",
              file=sys.stderr)

    def test_records_complete(self):
        for out in (self.anchored, self.free):
            with open(os.path.join(out, "summary.json")) as f:
                s = json.load(f)
            recs = t.loop_summary(s, "qbot")["records"]
            for sig in t.SIGNALS:
                ks = [int(r["k"]) for r in rows(out, sig)]
                self.assertGreater(len(ks), 0.9 * DURATION / PERIOD, f"{out}: {sig}")
                if sig != "state":  # one row per sample k, none lost
                    self.assertEqual(ks, list(range(ks[0], ks[0] + len(ks))), f"{out}: {sig}.csv has gaps")
                self.assertEqual(recs[sig]["lost"], 0, sig)
                self.assertEqual(recs[sig]["k_gaps"], 0, sig)

    def test_tolerance_decides_the_verdict(self):
        r = self.r_tight
        self.assertEqual(r.returncode, 0, r.describe())
        s = r.summary()
        self.assertEqual(s["timing"]["verdict"], "degraded", json.dumps(s["timing"]))
        reason = s["timing"]["reason"]
        m = re.match(r"^qbot: (measurement|measurement_q|command|command_q|input): (\d+) of (\d+) samples later than "
                     r"clock.timing_tolerance 1 us \((\d+\.\d) %, more than 1 %; lateness p99 \d+ us\)$", reason)
        self.assertTrue(m, reason)
        late, n, pct = int(m.group(2)), int(m.group(3)), float(m.group(4))
        self.assertGreater(100 * late, n)  # what the verdict means: more than 1 % late
        self.assertAlmostEqual(pct, 100.0 * late / n, delta=0.051)
        self.assertEqual(late, t.loop_summary(s, "qbot")["timing"]["signals"][m.group(1)]["late_samples"])
        # The status of the run is not touched: its timing is what is marked, and the launcher says
        # so on its own line (even with --quiet).
        self.assertEqual(s["status"], "ok")
        self.assertIn(f"ncs: timing degraded: {reason} (the emulator's own lateness", r.stderr)
        # Positive control: the same check on the default tolerance's anchored run finds no such line
        # unless its verdict is degraded.
        if self.r_anchored.summary()["timing"]["verdict"] == "ok":
            self.assertNotIn("timing degraded", self.r_anchored.stderr)

    def test_the_plant_counts_what_it_applies_late(self):
        """The plant switches to an input at the input's intended time when its integration has not
        gone past it, so what it counts late (its deadline misses) is what it applied late, not the
        input's arrival: at a 1 us tolerance, anchored, almost none of the inputs it applied (each
        arrived tens of microseconds after its intended time, which the input rows show). Without
        anchoring it switches at the arrival and nearly every input counts (negative control)."""
        for r in (self.r_tight, self.r_tight_free):
            self.assertEqual(r.returncode, 0, r.describe())
        n = int(DURATION / PERIOD)
        anchored = t.loop_summary(self.r_tight.summary(), "qbot")["processes"]["plant"]["deadline_misses"]
        free = t.loop_summary(self.r_tight_free.summary(), "qbot")["processes"]["plant"]["deadline_misses"]
        late_inputs = t.loop_summary(self.r_tight.summary(), "qbot")["timing"]["signals"]["input"]["late_samples"]
        print(f"\n  plant deadline misses at a 1 us tolerance: anchored {anchored} of {n} "
              f"(input rows late: {late_inputs}); anchoring off {free}", file=sys.stderr)
        self.assertGreater(late_inputs, n // 2)  # the inputs are late by the tolerance: the plant had to absorb it
        self.assertLess(anchored, n // 20)  # a rare input that comes after the next state is due
        self.assertGreater(free, n // 2)


if __name__ == "__main__":
    unittest.main(verbosity=2)
