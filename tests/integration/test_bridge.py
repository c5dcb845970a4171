#!/usr/bin/python3
"""ncs-bridge: the QBot 2e hardware-in-the-loop process, against the simulated base (ncs-kobuki-sim).

Real processes over loopback DDS (run inside a private network namespace when root; `tools/ncs test`
does that). Environment: NCS_BUILD_DIR (binaries in $NCS_BUILD_DIR/bin) and NCS_ROOT (the repository).

  - the full loop in real time converges near x_s = 1 and the base was commanded round(1000 v) of the
    virtual velocity the bridge published (the simulator's own log of received commands);
  - a killed controller: the watchdog commands zero speed within bridge.watchdog (+ margin) of the last
    fresh input, and the trip is counted;
  - garbage and bad checksums on the serial line: the run goes on, the counters show them;
  - a disconnected serial line, a bumper event, a base that goes silent: the base is stopped (where the
    line still works), the bridge stops with a clear error and a non-zero exit, the launcher reports it
    and exits non-zero, no ncs-* process is left;
  - SIGTERM to the bridge: the last command the base gets is zero speed;
  - refusal to run: lockstep clock, a missing device, a base that does not answer within
    bridge.connect_timeout.
Every test leaves no ncs-* process and no Fast DDS shared-memory file of its own behind.

Transport: the scenario's loopback transport, but without the shared-memory transport
(dds.shared_memory=false; data-sharing stays on), because `tools/ncs clean-shm` / the launcher's
final clean-up of a concurrent run deletes the `fastrtps_<segment>_el` lock files of live
processes (they are held open, not mapped) and breaks their shared-memory traffic. Set
NCS_TEST_BRIDGE_SHM=1 to run on the scenario's transport unchanged. For the same reason the
clean-up here removes only files that this test's own (dead) processes held, never others'.
"""
import csv
import json
import os
import pty
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

ROOT = os.environ.get("NCS_ROOT", os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
BUILD = os.environ.get("NCS_BUILD_DIR", os.path.join(ROOT, "build"))
os.environ["NCS_BUILD_DIR"] = BUILD  # the launcher (and its module, loaded below) honour it
PY = "/usr/bin/python3"
NCS = os.path.join(ROOT, "tools", "ncs")
SCENARIO = os.path.join(ROOT, "scenarios", "section5_bridge.yaml")
LOOP = "qbot"
# See the module docstring.
TRANSPORT = [] if os.environ.get("NCS_TEST_BRIDGE_SHM") == "1" else ["dds.shared_memory=false"]

# The launcher's package (tools/ncslib): its Proc (children die with us), DomainLock, terminate() and clean_shm().
sys.path.insert(0, os.path.join(ROOT, "tools"))
import ncslib as launcher  # noqa: E402


def exe(name):
    return os.path.join(BUILD, "bin", name)


def is_fast_shm(name):
    return name.startswith(("fast", "sem.fast"))


def shm_held_by(pid):
    """/dev/shm Fast DDS files a process has mapped or open (segment lock files are only open)."""
    return {n for n in launcher.shm_files_of([pid]) if is_fast_shm(n)}


def shm_held_by_anyone():
    names = set()
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            names |= shm_held_by(pid)
    return names


class ShmWatcher(threading.Thread):
    """Collects the shared-memory files held by this test's processes while they run."""

    def __init__(self, tag):
        super().__init__(daemon=True)
        self.tag, self.seen, self.stop_flag = tag, set(), threading.Event()

    def run(self):
        while not self.stop_flag.wait(0.2):
            for pid, _ in processes_with(self.tag):
                self.seen |= shm_held_by(pid)

    def stop(self):
        self.stop_flag.set()
        self.join(2)


def processes_with(tag):
    """(pid, cmdline) of live ncs-* processes whose command line mentions tag (this test's folder)."""
    out = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                argv = [a.decode(errors="replace") for a in f.read().split(b"\0") if a]
            with open(f"/proc/{pid}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[0] == "Z":
                    continue  # zombie: already dead
        except OSError:
            continue
        if argv and os.path.basename(argv[0]).startswith("ncs-") and any(tag in a for a in argv):
            out.append((int(pid), " ".join(argv)))
    return out


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def sim_log(path):
    """The simulator's log of received BaseControl commands: [(mono_ns, speed_mm_s, radius_mm)]."""
    return [(int(r["mono_ns"]), int(r["speed_mm_s"]), int(r["radius_mm"])) for r in read_csv(path)]


def interp(xs, ys, x):
    """Linear interpolation in increasing xs (clamped)."""
    if x <= xs[0]:
        return ys[0]
    if x >= xs[-1]:
        return ys[-1]
    lo, hi = 0, len(xs) - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xs[mid] <= x:
            lo = mid
        else:
            hi = mid
    w = (x - xs[lo]) / (xs[hi] - xs[lo]) if xs[hi] > xs[lo] else 0.0
    return ys[lo] + w * (ys[hi] - ys[lo])


def mm(v):
    """m/s -> mm/s rounded half away from zero, as the bridge's BaseControl encoding does."""
    x = abs(v) * 1000.0
    r = int(x + 0.5)
    return r if v >= 0 else -r


def watchdog_windows(log_text, watchdog, ramp):
    """[(from_ns, to_ns)] of watchdog trips reported in a bridge log (trip .. resume + ramp)."""
    out, start = [], None
    for line in log_text.splitlines():
        m = re.search(r"watchdog: no fresh input .*last fresh input at mono_ns=(\d+)", line)
        if m:
            start = int(m.group(1)) + int(watchdog * 1e9) - 5_000_000
            continue
        m = re.search(r"watchdog: fresh input again at mono_ns=(\d+)", line)
        if m and start is not None:
            out.append((start, int(m.group(1)) + int(ramp * 1e9)))
            start = None
    if start is not None:
        out.append((start, 1 << 62))
    return out


def wait_for(pred, timeout, step=0.05):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return pred()


def file_contains(path, text):
    try:
        with open(path, errors="replace") as f:
            return text in f.read()
    except OSError:
        return False


class BridgeTestBase(unittest.TestCase):
    def setUp(self):
        for name in ("ncs-bridge", "ncs-kobuki-sim", "ncs-check", "ncs-controller", "ncs-record"):
            if not os.access(exe(name), os.X_OK):
                self.fail(f"{exe(name)} not built: build first (tools/ncs build)")
        self.dir = tempfile.mkdtemp(prefix="ncs-test-bridge-")
        self.sims = []
        self.procs = []
        self.shm = ShmWatcher(self.dir)
        self.shm.start()

    def tearDown(self):
        # Our own helpers first (the simulators we started and the processes we started by hand).
        launcher.terminate(self.procs)
        for p in self.procs:
            p.log.close()
        for s in self.sims:
            if s.poll() is None:
                t.stop_process(s, signal.SIGTERM, 5)
        left = processes_with(self.dir)
        for pid, _ in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        wait_for(lambda: not processes_with(self.dir), 5.0)
        self.shm.stop()
        # Files our processes held that no live process holds any more: left by a killed process
        # (the controller we SIGKILL) or not yet removed by the launcher (it spares files < 2 s old).
        held = shm_held_by_anyone()
        ours = sorted(f for f in self.shm.seen
                      if "fastrtps_port" not in f  # port locks are shared by every participant on the host
                      and f not in held and os.path.exists(os.path.join("/dev/shm", f)))
        for f in ours:
            try:
                os.remove(os.path.join("/dev/shm", f))
            except OSError:
                pass
        if ours:
            sys.stderr.write(f"\n(removed {len(ours)} shared-memory file(s) of this test's dead processes)\n")
        leaked = [f for f in ours if os.path.exists(os.path.join("/dev/shm", f))]
        ok = not left and not leaked and not self._failed()
        if ok:
            shutil.rmtree(self.dir, ignore_errors=True)
        else:
            sys.stderr.write(f"\n(test output kept in {self.dir})\n")
        self.assertEqual(left, [], "ncs-* processes of this test were still running afterwards")
        self.assertEqual(leaked, [], "Fast DDS shared-memory files of this test could not be removed from /dev/shm")

    def _failed(self):
        result = getattr(getattr(self, "_outcome", None), "result", None)
        return result is not None and any(e[0] is self for e in result.errors + result.failures)

    # ---------------------------------------------------------------- helpers
    def start_sim(self, name="kobuki", control=True):
        link = os.path.join(self.dir, name + ".link")
        log = os.path.join(self.dir, name + "_commands.csv")
        cmd = [exe("ncs-kobuki-sim"), "--link", link, "--log", log, "--quiet"]
        ctl = None
        if control:
            ctl = os.path.join(self.dir, name + ".ctl")
            cmd += ["--control", ctl]
        errlog = open(os.path.join(self.dir, name + "_sim.log"), "w")
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=errlog, preexec_fn=launcher._child_setup)
        errlog.close()
        self.sims.append(p)
        self.assertTrue(wait_for(lambda: os.path.islink(link) and (ctl is None or os.path.exists(ctl)), 5.0),
                        "ncs-kobuki-sim did not create its link")
        return link, log, ctl

    def control(self, ctl, line):
        with open(ctl, "w") as f:
            f.write(line + "\n")

    def launch(self, out, sets=(), timeout=None):
        """tools/ncs run in the background; returns the Popen (stdout+stderr to out/launcher.log)."""
        os.makedirs(out, exist_ok=True)
        cmd = [PY, NCS, "run", SCENARIO, "--out", out, "--no-plot", "--quiet"]
        if timeout:
            cmd += ["--timeout", str(timeout)]
        for s in TRANSPORT + list(sets):
            cmd += ["--set", s]
        log = open(os.path.join(out, "launcher.log"), "w")
        p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        log.close()
        return p

    def wait_launcher(self, p, out, limit=240):
        try:
            rc = p.wait(limit)
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGINT)
            p.wait(30)
            self.fail(f"the launcher did not finish within {limit} s")
        with open(os.path.join(out, "launcher.log")) as f:
            return rc, f.read()

    def bridge_log(self, out):
        return os.path.join(out, "logs", f"bridge_{LOOP}.log")

    def wait_started(self, log_path, p=None, timeout=60):
        ok = wait_for(lambda: file_contains(log_path, f"loop {LOOP}: started") or (p is not None and p.poll() is not None),
                      timeout)
        self.assertTrue(ok and file_contains(log_path, f"loop {LOOP}: started"),
                        f"the bridge did not start the loop (see {log_path})")

    def wait_moving(self, cmd_log, p=None, timeout=60, window_ns=300_000_000):
        """Waits until the base has been commanded a non-zero speed for the last window_ns (the loop
        moves it), instead of sleeping a fixed time; returns when that holds."""
        def moving():
            try:
                cmds = sim_log(cmd_log)
            except (OSError, KeyError, ValueError):
                return False
            if not cmds or (p is not None and p.poll() is not None):
                return p is not None and p.poll() is not None
            recent = [c for c in cmds if c[0] >= cmds[-1][0] - window_ns]
            return cmds[-1][0] - cmds[0][0] >= window_ns and len(recent) >= 5 and all(c[1] != 0 for c in recent)
        ok = wait_for(moving, timeout)
        self.assertTrue(ok and (p is None or p.poll() is None), f"the base was not moving within {timeout} s ({cmd_log})")

    def counters(self, log_text):
        m = None
        for m in re.finditer(r"serial counters: (.*)", log_text):
            pass
        self.assertIsNotNone(m, "the bridge log has no final 'serial counters' line")
        return {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", m.group(1))}


class TestBridgeLoop(BridgeTestBase):
    def test_hil_run_converges_and_base_gets_the_virtual_velocity(self):
        out = os.path.join(self.dir, "run")
        rc, text = self.wait_launcher(self.launch(out), out)
        self.assertEqual(rc, 0, text)
        with open(os.path.join(out, "summary.json")) as f:
            summary = json.load(f)
        loop = summary["loops"][0]
        state = read_csv(os.path.join(out, LOOP, "state.csv"))
        self.assertGreater(len(state), 0.8 * 12.0 / 0.02, "too few state samples")
        ts = [float(r["t"]) for r in state]
        x1 = [float(r["x1"]) for r in state]
        v = [float(r["x2"]) for r in state]
        send = [int(r["send_ns"]) for r in state]
        tail = [x for tt, x in zip(ts, x1) if tt >= ts[-1] - 1.0]
        print(f"\nHIL run: final x1 = {loop['final_x1']:.4f} m (|e| = {loop['final_error']:.4f}), "
              f"overshoot {loop['overshoot']:.3f}, last second x1 in [{min(tail):.4f}, {max(tail):.4f}], "
              f"peak v {max(v):.3f} m/s", file=sys.stderr)
        # Convergence near x_s = 1: x1 is the measured odometry position, not the virtual one.
        self.assertLess(loop["final_error"], 0.05)
        self.assertTrue(all(abs(x - 1.0) < 0.05 for x in tail), tail)
        self.assertLess(abs(v[-1]), 0.05)
        self.assertGreater(max(x1), 0.9)  # it really moved
        # Pose = odometry: straight line (radius 0), so y and heading stay ~0 and pose_x == x1.
        self.assertTrue(all(abs(float(r["pose_y"])) < 1e-3 and abs(float(r["pose_heading"])) < 1e-3 for r in state))
        self.assertTrue(all(abs(float(r["pose_x"]) - float(r["x1"])) < 1e-12 for r in state))

        # What the base received (the simulator's log) against the virtual velocity the bridge published.
        cmds = sim_log(os.path.join(out, f"{LOOP}_kobuki_commands.csv"))
        run = [c for c in cmds if send[0] + 50_000_000 <= c[0] <= send[-1] - 50_000_000]
        self.assertGreater(len(run), 0.8 * 11.0 * 50, "fewer commands than one per feedback packet (50 Hz)")
        self.assertTrue(all(c[2] == 0 for c in cmds), "every command must be straight (radius 0)")
        self.assertGreater(max(abs(c[1]) for c in run), 300, "the base was never commanded a real speed")
        # Scenario limits: bridge.max_speed = 0.7 m/s is reached (the base lags the virtual
        # position); bridge.max_accel = 3 m/s^2 is above what v does, so the command is clamp(v).
        vmax = 0.7
        self.assertLessEqual(max(abs(c[1]) for c in cmds), 1000 * vmax, "bridge.max_speed not enforced")
        dvdt = [(v[i + 1] - v[i]) / (ts[i + 1] - ts[i]) for i in range(len(v) - 1) if ts[i + 1] > ts[i]]
        self.assertLess(max(abs(a) for a in dvdt), 3.0)
        with open(self.bridge_log(out)) as f:
            blog = f.read()
        # A loaded machine may stall the chain beyond bridge.watchdog: the bridge then rightly commands
        # zero, and ramps back. Those windows are not compared (the watchdog has its own test).
        windows = watchdog_windows(blog, 0.2, vmax / 3.0 + 0.1)
        bad, skipped = [], 0
        for mono, speed, _ in run:
            if any(a <= mono <= b for a, b in windows):
                skipped += 1
                continue
            vi = max(-vmax, min(vmax, interp(send, v, mono)))
            # 2 mm/s rounding/integration, plus 10 ms of timing slack at the local acceleration.
            j = min(range(len(send)), key=lambda i: abs(send[i] - mono))
            a = abs(dvdt[min(j, len(dvdt) - 1)])
            if abs(speed - mm(vi)) > 2 + 1000.0 * a * 0.010:
                bad.append((mono, speed, mm(vi)))
        print(f"commands: {len(run)} in the run, {len(bad)} off the published virtual velocity "
              f"({len(windows)} watchdog trip(s) under load, {skipped} commands not compared)", file=sys.stderr)
        self.assertGreater(len(run) - skipped, 0.5 * len(run))
        self.assertLessEqual(len(bad), 0.02 * len(run), bad[:10])
        # After the duration the base is left stopped.
        self.assertEqual(cmds[-1][1], 0)
        # Counters reported at the end: one feedback packet every 20 ms, unknown sub-payloads skipped.
        c = self.counters(blog)
        self.assertGreater(c["core_sensors"], 0.8 * 12.0 * 50)
        self.assertGreater(c["unknown_subpayloads"], c["core_sensors"] // 10)  # the simulator adds one every 7 packets
        self.assertEqual(summary["loops"][0]["processes"]["bridge"]["timeouts"], len(windows))


class TestBridgeWatchdog(BridgeTestBase):
    def test_killed_controller_stops_the_base_within_the_watchdog(self):
        watchdog = 0.2
        for attempt in (1, 2):
            r = self.kill_controller_run(attempt, watchdog)
            if not r["disturbed"] or attempt == 2:
                break
            print(f"\n(attempt {attempt}: the simulated base was starved of CPU around the kill "
                  f"(the bridge reported missing feedback); measuring again)", file=sys.stderr)
        t_last, t_kill, zero, cmds, m = r["t_last"], r["t_kill"], r["zero"], r["cmds"], r["m"]
        reaction = (zero[0][0] - t_last) * 1e-9
        print(f"\nwatchdog: controller killed {(t_kill - t_last) * 1e-6:.1f} ms after the last fresh input; "
              f"zero speed reached the base {reaction * 1e3:.1f} ms after that input (bridge.watchdog = "
              f"{watchdog * 1e3:.0f} ms; the bridge tripped after {float(m.group(1)):.1f} ms without input)",
              file=sys.stderr)
        self.assertLessEqual(reaction, watchdog + 0.15)
        # ... and it stays stopped: the actuator's safe inputs are not fresh inputs.
        self.assertTrue(all(c[1] == 0 for c in cmds if c[0] >= zero[0][0]))
        self.assertGreaterEqual(r["summary"]["loops"][0]["processes"]["bridge"]["timeouts"], 1)

    def kill_controller_run(self, attempt, watchdog):
        """Runs the loop by hand (not through the launcher, which would stop the run when the controller dies),
        kills the controller with SIGKILL while the base moves and returns what the logs show."""
        link, cmd_log, _ = self.start_sim(name=f"kobuki{attempt}", control=False)
        out = os.path.join(self.dir, f"run{attempt}")
        logdir = os.path.join(out, "logs")
        os.makedirs(logdir)
        resolved = os.path.join(out, "scenario.resolved.yaml")
        info = launcher.plan(SCENARIO, TRANSPORT + [f"loops.{LOOP}.bridge.device={link}", "clock.duration=7",
                                                    f"loops.{LOOP}.bridge.watchdog={watchdog}"], resolved)
        lock = launcher.DomainLock(info["domain"])
        procs = []
        try:
            # --out for every unit: they write the rows they publish (recording.collect: local).
            common = ["--scenario", resolved, "--domain", str(lock.domain), "--out", out]
            P = launcher.Proc
            procs.append(P("recorder", [exe("ncs-record")] + common + ["--all-loops"], logdir, "recorder"))
            roles = [("sensor", "ncs-sensor", []), ("uplink", "ncs-channel", ["--role", "uplink"]),
                     ("controller", "ncs-controller", []), ("downlink", "ncs-channel", ["--role", "downlink"]),
                     ("actuator", "ncs-actuator", [])]
            by_role = {}
            for role, name, extra in roles:
                by_role[role] = P(role, [exe(name)] + common + ["--loop", LOOP] + extra, logdir, "middle")
                procs.append(by_role[role])
            bridge = P("bridge", [exe("ncs-bridge")] + common + ["--loop", LOOP], logdir, "plant")
            procs.append(bridge)
            self.procs += procs
            self.wait_started(bridge.log_path, bridge.p)
            self.wait_moving(cmd_log, bridge.p)
            by_role["controller"].p.kill()
            t_kill = time.monotonic_ns()
            by_role["controller"].p.wait()
            rc = bridge.p.wait(30)
            self.assertEqual(rc, 0, "the bridge must survive a dead controller and finish its run:\n" + bridge.tail(20))
            launcher.terminate([p for p in procs if p.kind == "middle"])
            procs[0].p.wait(40)
        finally:
            lock.release()
        with open(bridge.log_path) as f:
            blog = f.read()
        # The trip after the kill (a loaded machine may have caused earlier ones).
        trips = [m for m in re.finditer(r"watchdog: no fresh input for ([\d.]+) ms .*last fresh input at mono_ns=(\d+)",
                                        blog) if int(m.group(2)) > t_kill - 1_000_000_000]
        self.assertTrue(trips, "the bridge did not report the watchdog trip:\n" + blog[-3000:])
        m = trips[-1]
        # The last fresh (non-timeout) input, as the recorder saw the actuator publish it.
        inputs = read_csv(os.path.join(out, LOOP, "input.csv"))
        fresh = [int(r["send_ns"]) for r in inputs if int(r["flags"]) & 16 == 0]
        self.assertTrue(fresh)
        t_last = max(fresh)
        self.assertLess(t_last, t_kill + 50_000_000, "fresh inputs after the controller was killed?")
        self.assertLessEqual(abs(int(m.group(2)) - t_last), 5_000_000, "bridge and recorder disagree on the last input")
        cmds = sim_log(cmd_log)
        before = [c for c in cmds if t_last - 200_000_000 <= c[0] <= t_last]
        self.assertTrue(before and all(c[1] != 0 for c in before), "the base was not moving before the kill")
        zero = [c for c in cmds if c[0] > t_last and c[1] == 0]
        self.assertTrue(zero, "no zero-speed command after the controller died")
        with open(os.path.join(out, "summary.json")) as f:
            summary = json.load(f)
        return {"t_last": t_last, "t_kill": t_kill, "zero": zero, "cmds": cmds, "m": m, "summary": summary,
                "disturbed": "no feedback from the base" in blog}


class TestBridgeSerialFaults(BridgeTestBase):
    def test_garbage_and_bad_checksums_are_counted_and_the_run_goes_on(self):
        link, cmd_log, ctl = self.start_sim()
        out = os.path.join(self.dir, "run")
        p = self.launch(out, [f"loops.{LOOP}.bridge.device={link}", "clock.duration=8"])
        self.wait_started(self.bridge_log(out), p)
        self.wait_moving(cmd_log, p)
        self.control(ctl, "garbage 300")
        time.sleep(0.3)
        self.control(ctl, "corrupt 3")
        time.sleep(0.5)
        self.control(ctl, "garbage 100")
        rc, text = self.wait_launcher(p, out)
        self.assertEqual(rc, 0, text)
        with open(self.bridge_log(out)) as f:
            blog = f.read()
        c = self.counters(blog)
        print(f"\nserial counters after injection: {c}", file=sys.stderr)
        self.assertGreaterEqual(c["garbage_bytes"], 400)
        self.assertGreaterEqual(c["checksum_errors"], 3)
        self.assertGreater(c["unknown_subpayloads"], 0)
        self.assertIn("serial line errors", blog)  # reported while running, not only at the end
        with open(os.path.join(out, "summary.json")) as f:
            # The loop goes on through the faults (a loaded host may trip the watchdog: looser than the clean run).
            self.assertLess(json.load(f)["loops"][0]["final_error"], 0.3)

    def test_disconnect_stops_the_run_with_a_clear_error(self):
        link, cmd_log, ctl = self.start_sim()
        out = os.path.join(self.dir, "run")
        p = self.launch(out, [f"loops.{LOOP}.bridge.device={link}"])
        self.wait_started(self.bridge_log(out), p)
        self.wait_moving(cmd_log, p)
        self.control(ctl, "disconnect")
        rc, text = self.wait_launcher(p, out, limit=60)
        self.assertNotEqual(rc, 0, text)
        self.assertIn(f"bridge/{LOOP} failed (exit code 1)", text)
        self.assertIn(f"serial line {link} lost", text)  # the launcher shows the bridge's last lines
        with open(self.bridge_log(out)) as f:
            self.assertIn(f"serial line {link} lost", f.read())
        # Only our simulator may still run (it waits for a reconnect); the launcher left nothing.
        sim_pids = {s.pid for s in self.sims}
        self.assertEqual([x for x in processes_with(self.dir) if x[0] not in sim_pids], [])

    def test_bumper_stops_the_base_and_fails_the_run(self):
        link, cmd_log, ctl = self.start_sim()
        out = os.path.join(self.dir, "run")
        p = self.launch(out, [f"loops.{LOOP}.bridge.device={link}"])
        self.wait_started(self.bridge_log(out), p)
        self.wait_moving(cmd_log, p)
        t_bump = time.monotonic_ns()
        self.control(ctl, "bump 2")
        rc, text = self.wait_launcher(p, out, limit=60)
        self.assertNotEqual(rc, 0, text)
        self.assertIn("bumper pressed (centre)", text)
        cmds = sim_log(cmd_log)
        self.assertTrue(any(c[1] != 0 for c in cmds if c[0] < t_bump), "the base was not moving before the bump")
        after = [c for c in cmds if c[0] > t_bump]
        self.assertTrue(after and after[-1][1] == 0, "the last command after the bump must be zero speed")
        first_zero = next(c for c in after if c[1] == 0)
        self.assertTrue(all(c[1] == 0 for c in after if c[0] >= first_zero[0]), "the base moved again after the stop")


    def test_silent_base_is_stopped_then_the_run_fails(self):
        link, cmd_log, ctl = self.start_sim()
        out = os.path.join(self.dir, "run")
        p = self.launch(out, [f"loops.{LOOP}.bridge.device={link}"])
        self.wait_started(self.bridge_log(out), p)
        self.wait_moving(cmd_log, p)
        t_silent = time.monotonic_ns()
        self.control(ctl, "silent")  # no feedback any more; the simulator still reads commands
        rc, text = self.wait_launcher(p, out, limit=60)
        self.assertNotEqual(rc, 0, text)
        self.assertIn("stopped answering: no feedback for", text)
        self.assertIn("bridge.connect_timeout", text)
        cmds = sim_log(cmd_log)
        self.assertTrue(any(c[1] != 0 for c in cmds if t_silent - 200_000_000 < c[0] < t_silent),
                        "the base was not moving before the silence")
        after = [c for c in cmds if c[0] > t_silent]
        self.assertTrue(after and after[-1][1] == 0)
        first_zero = next(c for c in after if c[1] == 0)
        self.assertTrue(all(c[1] == 0 for c in after if c[0] >= first_zero[0]))
        print(f"\nfeedback silence: zero speed commanded {(first_zero[0] - t_silent) * 1e-6:.0f} ms after the "
              f"base went silent (bridge.watchdog = 200 ms)", file=sys.stderr)


class TestBridgeSignal(BridgeTestBase):
    def test_sigterm_stops_the_base(self):
        out = os.path.join(self.dir, "run")
        p = self.launch(out)
        self.wait_started(self.bridge_log(out), p)
        self.wait_moving(os.path.join(out, f"{LOOP}_kobuki_commands.csv"), p)
        bridges = [pid for pid, cmd in processes_with(self.dir) if os.path.basename(cmd.split()[0]) == "ncs-bridge"]
        self.assertEqual(len(bridges), 1)
        t_sig = time.monotonic_ns()
        os.kill(bridges[0], signal.SIGTERM)
        self.wait_launcher(p, out, limit=90)
        cmds = sim_log(os.path.join(out, f"{LOOP}_kobuki_commands.csv"))
        self.assertTrue(any(c[1] != 0 for c in cmds if t_sig - 200_000_000 < c[0] < t_sig), "the base was not moving")
        after = [c for c in cmds if c[0] > t_sig]
        self.assertTrue(after, "no command after SIGTERM")
        self.assertEqual(after[-1][1], 0, "the last command after SIGTERM must be zero speed")
        first_zero = next(c for c in after if c[1] == 0)
        self.assertTrue(all(c[1] == 0 for c in after if c[0] >= first_zero[0]))
        print(f"\nSIGTERM: zero speed reached the base {(first_zero[0] - t_sig) * 1e-6:.1f} ms after the signal",
              file=sys.stderr)


class TestBridgeRefusals(BridgeTestBase):
    def run_bridge(self, sets, timeout=60):
        resolved = os.path.join(self.dir, "scenario.resolved.yaml")
        # Unsecured on purpose: a device path that is not a pseudo-terminal counts as a real base,
        # for which DDS Security is on by default (docs/SECURITY.md); these tests are about the line.
        info = launcher.plan(SCENARIO, TRANSPORT + ["dds.security.enabled=false"] + list(sets), resolved)
        lock = launcher.DomainLock(info["domain"])
        try:
            p = subprocess.run([exe("ncs-bridge"), "--scenario", resolved, "--domain", str(lock.domain), "--loop", LOOP,
                                "--out", self.dir],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=timeout)
        finally:
            lock.release()
        return p.returncode, p.stdout

    def test_lockstep_is_refused(self):
        # Refused at validation, before any process starts: the scenario names clock.mode.
        p = subprocess.run([exe("ncs-check"), SCENARIO, "--set", f"loops.{LOOP}.bridge.device=/nonexistent",
                            "--set", "clock.mode=lockstep"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.assertEqual(p.returncode, 2, p.stdout)
        self.assertIn("clock.mode", p.stdout)
        self.assertIn("realtime", p.stdout)
        # And the bridge itself refuses a lockstep scenario handed to it directly.
        resolved = os.path.join(self.dir, "lockstep.resolved.yaml")
        launcher.plan(SCENARIO, TRANSPORT + [f"loops.{LOOP}.bridge.device=/nonexistent"], resolved)
        with open(resolved) as f:
            text = f.read().replace("mode: realtime", "mode: lockstep")
        with open(resolved, "w") as f:
            f.write(text)
        b = subprocess.run([exe("ncs-bridge"), "--scenario", resolved, "--domain", "0", "--loop", LOOP, "--out", self.dir],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=60)
        self.assertNotEqual(b.returncode, 0, b.stdout)
        self.assertIn("realtime", b.stdout)

    def test_silent_base_is_refused_after_connect_timeout(self):
        master, slave = pty.openpty()  # a serial line on which nothing ever answers
        try:
            tty = os.ttyname(slave)
            rc, text = self.run_bridge([f"loops.{LOOP}.bridge.device={tty}", f"loops.{LOOP}.bridge.connect_timeout=0.5"])
        finally:
            os.close(slave)
            os.close(master)
        self.assertNotEqual(rc, 0, text)
        self.assertIn("did not answer within bridge.connect_timeout", text)
        self.assertIn(tty, text)

    def test_missing_device_is_refused(self):
        dev = os.path.join(self.dir, "no-such-tty")
        rc, text = self.run_bridge([f"loops.{LOOP}.bridge.device={dev}"])
        self.assertNotEqual(rc, 0, text)
        self.assertIn(dev, text)
        self.assertIn("cannot open the serial line", text)


if __name__ == "__main__":
    unittest.main(verbosity=2)
