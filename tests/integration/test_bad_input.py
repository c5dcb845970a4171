"""Bad samples on every input topic of a running loop are counted and rejected, and change nothing.

ncs-inject (tools/inject_main.cpp) joins the run's domain and publishes, once the plant reports
progress, on every topic of loop qbot: samples of another loop (header.loop = "intruder"), a
huge k (1e15), a stale k (0), NaN values, short sequences, channel statistics of another loop or
of the wrong direction, another loop's heartbeat saying its sensor FAILED.

- Real time (scenarios/section5_realtime.yaml, 5 s at 100 Hz): summary.json counts every injected
  kind on every topic for every role that reads it (loops[].rejected.<role>.<topic>.<reason> > 0),
  the run succeeds, and final x1 and error are those of a clean run of the same scenario within
  the tolerance of tests/integration/test_realtime.py.
- Lockstep (scenarios/section5.yaml, Case II): the same injection; every injected sample is
  counted exactly once per reader, and the records equal ncs-sim bit for bit.
"""
import json
import os
import subprocess
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

LOOP, OTHER = "qbot", "intruder"
# Who reads which topic (docs/TOPICS.md).
READERS = {
    "state": ["sensor", "recorder"],
    "measurement": ["uplink", "recorder"],
    "measurement_q": ["controller", "recorder"],
    "command": ["downlink", "recorder"],
    "command_q": ["actuator", "recorder"],
    "input": ["plant", "recorder"],
    "telemetry": ["recorder"],
    "uplink_stats": ["recorder"],
    "downlink_stats": ["recorder"],
    # every process reads its loop's heartbeats (the runtime's link: the plant's start gating and
    # peer failures, the others' end of the run)
    "heartbeat": ["plant", "sensor", "uplink", "controller", "downlink", "actuator", "recorder"],
}
STATUS_TOPICS = {"uplink_stats", "downlink_stats", "heartbeat"}  # KEEP_LAST(1): a sample may be replaced
# As tests/integration/test_realtime.py: 3 % of the unit step.
FINAL_ERROR = 0.03


def inject(out, after_k, timeout=120):
    """Waits for the run's plant, then runs ncs-inject against its domain; returns the parsed
    JSON line ncs-inject prints (what it injected)."""
    t.wait_for_processes(out, ["ncs-plant", "ncs-record"], timeout=60)
    argv = next(a for _, a in t.run_processes(out) if os.path.basename(a[0]) == "ncs-plant")
    cmd = [os.path.join(t.BIN, "ncs-inject"), "--scenario", argv[argv.index("--scenario") + 1],
           "--domain", argv[argv.index("--domain") + 1], "--loop", LOOP, "--as-loop", OTHER,
           "--after-k", str(after_k)]
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=t.env(), timeout=timeout)
    if p.returncode != 0:
        raise AssertionError(f"$ {' '.join(cmd)}\nexit {p.returncode}\n{p.stderr}\n{p.stdout}")
    return json.loads(p.stdout.strip().splitlines()[-1])


class BadInput(t.RunTestCase):
    SCRATCH = "bad-input"
    EXCLUSIVE = True  # a real-time run: nothing else next to it

    def run_injected(self, scenario_file, name, sets, after_k):
        out = self.scratch.sub(name)
        p = t.start_launcher(t.scenario(scenario_file), out, sets)
        try:
            injected = inject(out, after_k)
        except AssertionError as e:
            r = t.finish_launcher(p, timeout=180)
            raise AssertionError(f"{e}\n--- the run ---\n{r.describe()}") from None
        r = t.finish_launcher(p, timeout=180)
        self.assertEqual(r.returncode, 0, r.describe())
        return out, r, injected

    def check_rejected(self, loop, injected, exact, recorder_observes=True):
        """recorder_observes: False in lockstep, where the units write the signal files themselves
        (recording.collect: local) and the recorder reads only the status topics."""
        rejected = loop["rejected"]
        self.assertEqual(set(injected["injected"]), set(READERS), "ncs-inject skipped a topic")
        problems = []
        for topic, kinds in injected["injected"].items():
            for role in READERS[topic]:
                if role == "recorder" and not recorder_observes and topic not in STATUS_TOPICS:
                    self.assertNotIn(topic, rejected.get("recorder", {}), "the recorder read a sample topic")
                    continue
                for kind, n in kinds.items():
                    got = rejected.get(role, {}).get(topic, {}).get(kind, 0)
                    if got <= 0 or (exact and topic not in STATUS_TOPICS and got != n):
                        problems.append(f"{role} {topic}.{kind}: {got} rejected of {n} injected")
        self.assertFalse(problems, "\n".join(problems) + "\nrejected: " + json.dumps(rejected, indent=1))
        # Every process finished normally (the forged FAILED heartbeat of another loop stopped nothing),
        # and its heartbeat carried the counts.
        for role, proc in loop["processes"].items():
            self.assertEqual(proc["state"], 3, f"{role}: {proc}")
            if role in rejected:
                self.assertEqual(proc["rejected"], sum(sum(r.values()) for r in rejected[role].values()), role)

    def test_realtime(self):
        clean_out = self.scratch.sub("rt-clean")
        # The recorder observes here (recording.collect: observer), so that its own input checks are
        # tested in real time too; the units' checks are the same either way (local recording, the
        # default, is the lockstep case). The observer is niced below the SCHED_FIFO loop and may
        # lose a sample in the injector's burst (counted, reported): what is tested here is which
        # samples are rejected, so a loss does not fail the run (recording.allow_loss).
        observe = ["recording.collect=observer", "recording.allow_loss=true"]
        clean = t.run_launcher(t.scenario("section5_realtime.yaml"), clean_out, observe)
        self.assertEqual(clean.returncode, 0, clean.describe())
        c = t.loop_summary(clean.summary(), LOOP)
        self.assertEqual(c["rejected"], {}, "a clean run rejected samples")

        out, r, injected = self.run_injected("section5_realtime.yaml", "rt-injected", observe, after_k=100)
        loop = t.loop_summary(r.summary(), LOOP)
        print(f"\n  realtime: injected after k = {injected['after_k']}; final x1 {loop['final_x1']:.4f} "
              f"(clean {c['final_x1']:.4f}), error {loop['final_error']:.4f} (clean {c['final_error']:.4f}); "
              f"rejected {json.dumps(loop['rejected'])}", file=sys.stderr)
        self.check_rejected(loop, injected, exact=False)
        # The loop's result is that of the clean run.
        for s in (c, loop):
            self.assertLess(s["final_error"], FINAL_ERROR)
        self.assertLess(abs(loop["final_x1"] - c["final_x1"]), FINAL_ERROR)
        self.assertEqual(loop["actuator_timeouts"], 0)
        # Nothing injected reached the records: every recorded sample is of this loop, finite, in order.
        state = t.load(out, LOOP, "state")
        ks = state.col("k")
        self.assertEqual(ks, sorted(set(ks)), "recorded states out of order or repeated")
        self.assertLess(max(ks), 1e6)
        for sig in t.SIGNALS:
            tab = t.load(out, LOOP, sig)
            for row in tab.rows:
                self.assertTrue(all(x == x and abs(x) != float("inf") for x in row), f"{sig}: {row}")

    def test_lockstep_equals_sim(self):
        # 6000 steps: a few seconds at ~1500 steps/s, time for ncs-inject to join mid-run.
        sets = ["clock.duration=60"]
        out, r, injected = self.run_injected("section5.yaml", "ls-injected", sets, after_k=300)
        sim = self.scratch.sub("ls-sim")
        s = t.run_sim(t.scenario("section5.yaml"), sim, sets)
        self.assertEqual(s.returncode, 0, s.describe())
        loop = t.loop_summary(r.summary(), LOOP)
        cmp = t.compare_runs(out, sim)
        print(f"\n  lockstep: injected after k = {injected['after_k']}; {cmp}; rejected {json.dumps(loop['rejected'])}",
              file=sys.stderr)
        self.check_rejected(loop, injected, exact=True, recorder_observes=False)
        self.assertFalse(cmp.problems, str(cmp))
        self.assertEqual(cmp.max_diff, 0.0, f"lockstep run with injected samples differs from ncs-sim: {cmp}")
        self.assertEqual(len(t.load(out, LOOP, "state")), 6001)


if __name__ == "__main__":
    unittest.main(verbosity=2)
