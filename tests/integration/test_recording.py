"""Recording that never loses a sample (recorder/recorder_node.cpp, docs/TOPICS.md "Recording"):

- lockstep under load, twice: the units writing the files (recording.collect: local, the
  default) and the recorder observing every topic (collect: observer): 20000 steps
  (scenarios/section5.yaml, clock.duration = 200) with two
  busy-looping processes competing for the CPU (at nice 10: the loop's units, at nice 0, take
  the CPU first, the recorder, reniced to 19 (every thread) once the run started, last; with the hogs at nice 0
  the recorder gets ~1.5 % of a core, ~40 steps/s on 2 cores: 20000 steps would take 8 min) and
  the launcher's hang detection at 10 s (a nice-19 process starved for more than 1 s is not
  hung): every row of every
  signal is recorded (summary.json "records": no row missing, nothing lost) and equals ncs-sim
  bit for bit; the recorder's memory stays bounded while it runs (VmRSS / VmHWM of
  /proc/<pid>/status below 30 MB) since rows are streamed to disk;
- crash safety in real time (scenarios/section5_realtime.yaml) and in lockstep (local
  recording, 20000 steps): kill -9 of the recorder, and
  separately of the plant, mid-run: the CSV files on disk hold the samples up to at most 1 s
  before the kill (the last row's send_ns, CLOCK_MONOTONIC, against the kill time), every
  file is valid CSV up to its last complete row, summary.json exists and says "failed" with a
  reason, and `tools/ncs summarize OUT` rebuilds summary.json and the figures from the files.
"""
import glob
import os
import signal
import subprocess
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

LOCKSTEP = t.scenario("section5.yaml")
REALTIME = t.scenario("section5_realtime.yaml")
STEPS = 20000
RSS_LIMIT_KB = 30 * 1024


def status_kb(pid, key):
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


def last_row(path):
    """The last complete row of a CSV as {column: text}, and whether a partial line followed."""
    with open(path) as f:
        text = f.read()
    partial = not text.endswith("\n")
    lines = text[:text.rfind("\n") + 1].splitlines()
    header = lines[0].split(",")
    if len(lines) < 2:
        return None, partial
    row = lines[-1].split(",")
    assert len(row) == len(header), f"{path}: last complete row has {len(row)} fields, header {len(header)}"
    return dict(zip(header, row)), partial


class LockstepUnderLoad(unittest.TestCase):
    def setUp(self):
        self.lock = t.HostLock(exclusive=True).acquire()  # the hogs must not slow other tests' runs
        self.scratch = t.Scratch("recording-load")
        self.hogs = []

    def tearDown(self):
        for h in self.hogs:
            if h.poll() is None:
                h.kill()
                h.wait()
        self.scratch.cleanup()
        self.lock.release()

    def test_every_step_recorded_under_load_observer(self):
        """recording.collect: observer: the recorder reads every topic, at nice 19, and the plant
        waits for its acknowledgments; its memory stays bounded."""
        self.loaded_run("observer", "ncs-record")

    def test_every_step_recorded_under_load_local(self):
        """recording.collect: local (the lockstep default): the units write the files; the
        controller (two files, the widest rows) keeps bounded memory."""
        self.loaded_run("local", "ncs-controller")

    def loaded_run(self, collect, watched):
        sets = [f"clock.duration={STEPS * 0.01:g}", f"recording.collect={collect}"]
        sim = t.run_sim(LOCKSTEP, self.scratch.sub("sim"), sets)
        self.assertEqual(sim.returncode, 0, sim.describe())
        self.hogs = [subprocess.Popen(["nice", "-n", "10", t.PYTHON, "-c", "while True: pass"]) for _ in range(2)]
        out = self.scratch.sub("run")
        old = os.environ.get("NCS_HANG_AFTER")
        os.environ["NCS_HANG_AFTER"] = "10"
        try:
            p = t.start_launcher(LOCKSTEP, out, sets)
        finally:
            if old is None:
                del os.environ["NCS_HANG_AFTER"]
            else:
                os.environ["NCS_HANG_AFTER"] = old
        pids = t.wait_for_processes(out, ["ncs-record", watched], timeout=60)
        rec = pids["ncs-record"]
        # Once the run started (progress.json: every middleware thread exists), nice 19 for
        # every thread of the recorder (renice -p changes one thread on Linux).
        deadline = time.time() + 60
        while not os.path.exists(os.path.join(out, "progress.json")) and time.time() < deadline:
            time.sleep(0.05)
        tids = os.listdir(f"/proc/{rec}/task")
        subprocess.run(["renice", "-n", "19", "-p"] + tids, stdout=subprocess.DEVNULL, check=True)
        rss, hwm = [], 0
        while p.poll() is None:
            v, h = status_kb(pids[watched], "VmRSS"), status_kb(pids[watched], "VmHWM")
            if v is not None:
                rss.append(v)
                hwm = max(hwm, h or 0)
            time.sleep(0.5)
        r = t.finish_launcher(p, timeout=600, track_shm=False)
        for h in self.hogs:
            h.kill()
        self.assertEqual(r.returncode, 0, r.describe())
        sys.stderr.write(f"[collect {collect}: {STEPS} lockstep steps under load in {r.seconds:.1f} s; {watched} VmRSS max "
                         f"{max(rss) / 1024:.1f} MB over {len(rss)} samples, VmHWM {hwm / 1024:.1f} MB]\n")
        s = r.summary()
        self.assertEqual(s["status"], "ok", s.get("reason"))
        loop = t.loop_summary(s, "qbot")
        for sig, rr in loop["records"].items():
            self.assertEqual(rr["rows"], STEPS + 1, f"{sig}: {rr}")
            self.assertEqual(rr["missing"], 0, f"{sig}: {rr}")
            self.assertEqual(rr["lost"], 0, f"{sig}: {rr}")
        self.assertEqual(loop["samples"], STEPS + 1)
        cmp = t.compare_runs(out, sim.out)
        self.assertTrue(cmp.ok(0.0), f"lockstep run under load differs from ncs-sim: {cmp}")
        # Memory: bounded whatever the duration (nothing of the run is kept in memory).
        self.assertGreater(len(rss), 10, f"too few memory samples of {watched}")
        self.assertLess(hwm, RSS_LIMIT_KB, f"{watched} peak RSS {hwm} kB")
        # No growth with the run: the last quarter's RSS is within 2 MB of the first quarter's.
        q = max(1, len(rss) // 4)
        self.assertLess(max(rss[-q:]) - max(rss[:q]), 2048, f"{watched} RSS grows: {rss[:q]} ... {rss[-q:]}")


class CrashSafety(unittest.TestCase):
    def setUp(self):
        self.lock = t.HostLock(exclusive=True).acquire()  # real time: alone on the host
        self.scratch = t.Scratch("recording-crash")

    def tearDown(self):
        self.scratch.cleanup()
        self.lock.release()

    def kill_mid_run(self, victim, name, scenario=REALTIME, sets=("clock.duration=12",)):
        out = self.scratch.sub(name)
        p = t.start_launcher(scenario, out, list(sets))
        # Lockstep: the units write the signal files themselves (recording.collect: local), so a
        # killed unit may leave a partial last line in its own files; everything else never does.
        own = {"ncs-plant": {"state"}} if scenario == LOCKSTEP else {}
        pids = t.wait_for_processes(out, ["ncs-record", victim], timeout=60)
        # Wait until the run is well under way (state rows on disk), then kill.
        state = os.path.join(out, "qbot", "state.csv")
        deadline = time.time() + 60
        while time.time() < deadline:
            if os.path.exists(state) and os.path.getsize(state) > 20000:
                break
            time.sleep(0.1)
        time.sleep(2.0)
        os.kill(pids[victim], signal.SIGKILL)
        kill_ns = time.monotonic_ns()
        r = t.finish_launcher(p, timeout=120)
        self.assertNotEqual(r.returncode, 0, r.describe())
        # The files on disk: valid CSV up to the last complete row, the samples up to at most
        # 1 s before the kill (a killed recorder loses what it had not flushed: <= 100 ms).
        for sig in t.SIGNALS:
            path = os.path.join(out, "qbot", sig + ".csv")
            row, partial = last_row(path)
            self.assertIsNotNone(row, f"{path}: no row recorded")
            self.assertFalse(partial and victim != "ncs-record" and sig not in own.get(victim, ()),
                             f"{path}: partial last line")
            age = (kill_ns - int(row["send_ns"])) * 1e-9
            self.assertLess(age, 1.0, f"{path}: last row sent {age:.2f} s before the kill of {victim}")
            table = t.load(out, "qbot", sig)  # the tests' loader ignores a partial last line
            self.assertGreater(len(table), 100, f"{path}: {len(table)} rows")
        s = r.summary()
        self.assertEqual(s["status"], "failed", s)
        self.assertIn(victim.replace("ncs-", ""), s["reason"])
        recs = t.loop_summary(s, "qbot")["records"]
        self.assertGreater(recs["state"]["rows"], 100, recs)
        self.assertIsNotNone(recs["state"]["last_k"])
        # ncs summarize rebuilds summary.json and the figures from the files.
        os.remove(os.path.join(out, "summary.json"))
        for f in glob.glob(os.path.join(out, "figures", "*.png")):
            os.remove(f)
        sp = subprocess.run([t.PYTHON, t.LAUNCHER, "summarize", out, "--quiet"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=t.env(), timeout=120)
        self.assertEqual(sp.returncode, 0, sp.stderr)
        s2 = r.summary()
        self.assertEqual(s2["status"], "failed", s2)
        self.assertEqual(t.loop_summary(s2, "qbot")["records"]["state"]["rows"], recs["state"]["rows"])
        self.assertTrue(glob.glob(os.path.join(out, "figures", "*.png")), f"no figures in {out}: {sp.stderr}")
        return s2

    def test_kill_recorder(self):
        self.kill_mid_run("ncs-record", "kill-recorder")

    def test_kill_plant(self):
        self.kill_mid_run("ncs-plant", "kill-plant")

    # Lockstep, the units writing the files (recording.collect: local, the default): 20000 steps
    # (~13 s here), killed ~2 s after the first 20 kB of state rows reached the disk.
    def test_kill_recorder_lockstep(self):
        self.kill_mid_run("ncs-record", "kill-recorder-ls", LOCKSTEP, [f"clock.duration={STEPS * 0.01:g}"])

    def test_kill_plant_lockstep(self):
        self.kill_mid_run("ncs-plant", "kill-plant-ls", LOCKSTEP, [f"clock.duration={STEPS * 0.01:g}"])


if __name__ == "__main__":
    unittest.main()
