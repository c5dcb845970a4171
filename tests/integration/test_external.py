"""External units (docs/EXTERNAL.md): a unit of the loop is the user's own program, of another
DDS vendor or not, meeting the topic contract only.

- A Cyclone DDS C reader (examples/cyclone_controller/state_reader.c) reads a live run's states:
  the rows it prints are the plant's (state.csv) for the same k.
- The Cyclone DDS C controller (examples/cyclone_controller/controller.c, the Section V law in C)
  replaces ncs-controller (loops.qbot.controller.external: true) in a lockstep Case II run: the run
  equals ncs-sim to 1e-9; in real time at 100 Hz the loop converges.
- The Fast DDS C++ example controller (examples/fastdds_controller) does the same (lockstep, real time).
- An external unit that never appears: the launcher names the unit and the topics it waited
  for and exits non-zero before the loop starts, leaving no process behind.
- dds.ros2_names: the Cyclone reader finds the states under the ROS 2 names (rt/ncs/<loop>/state,
  ncs::msg::dds_::PlantState_), and not under the plain ones; dds.profiles_file with port base
  7000: a reader on port base 7000 hears the run, one on the standard ports does not. Each
  negative reader runs beside a positive one against the same live run and must end by its own
  timeout while the run still goes.
The examples are built by CMake when their dependency is installed (tools/deps.sh installs
cyclonedds-dev and cyclonedds-tools); a missing example binary fails these tests.
"""
import os
import re
import signal
import subprocess
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

TOL = 1e-9
CYCLONE_CONTROLLER = os.path.join(t.BIN, "ncs-example-cyclone-controller")
CYCLONE_READER = os.path.join(t.BIN, "ncs-example-cyclone-reader")
FASTDDS_CONTROLLER = os.path.join(t.BIN, "ncs-example-fastdds-controller")
EXTERNAL_CONTROLLER = "loops.qbot.controller.external=true"
SECTION5 = t.scenario("section5.yaml")
REALTIME = t.scenario("section5_realtime.yaml")
# examples/cyclone_controller/loopback.h's configuration (the readers' default).
LOOPBACK_CYCLONE = ("<CycloneDDS><Domain id=\"any\"><General><Interfaces><NetworkInterface address=\"127.0.0.1\"/>"
                    "</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto"
                    "</ParticipantIndex><MaxAutoParticipantIndex>119</MaxAutoParticipantIndex><Peers><Peer "
                    "address=\"127.0.0.1\"/></Peers></Discovery></Domain></CycloneDDS>")


def require(path):
    if not os.access(path, os.X_OK):
        raise AssertionError(f"{path} was not built: install cyclonedds-dev and cyclonedds-tools (tools/deps.sh) "
                             f"and re-run cmake")


def wait_domain(p, timeout=30.0):
    """The domain the launcher chose, from its start line ('..., domain N, output DIR')."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        with open(p.ncs_files[3]) as f:
            m = re.search(r"\bdomain (\d+)\b", f.read())
        if m:
            return int(m.group(1))
        if p.poll() is not None:
            break
        time.sleep(0.05)
    raise AssertionError("the launcher printed no domain")


def stop(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, out, err


class ExternalUnits(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.host = t.HostLock(exclusive=False).acquire()
        cls.scratch = t.Scratch("external")
        cls.ports = t.PortOrphans()

    @classmethod
    def tearDownClass(cls):
        cls.scratch.cleanup()
        cls.ports.remove("external tests")
        cls.host.release()

    def run_with_external(self, name, scenario, sets, controller_cmd):
        """Starts the launcher with the controller external, then the external controller on the
        launcher's domain; returns (launcher result, controller (rc, stdout, stderr))."""
        out = self.scratch.sub(name)
        p = t.start_launcher(scenario, out, sets + [EXTERNAL_CONTROLLER])
        domain = wait_domain(p)
        ext = subprocess.Popen(controller_cmd + ["--domain", str(domain), "--loop", "qbot"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            r = t.finish_launcher(p, timeout=180)
        finally:
            ext_result = stop(ext)
        return r, ext_result

    def check_equals_sim(self, name, controller_cmd):
        sets = ["clock.duration=5"]
        r, ext = self.run_with_external(name, SECTION5, sets, controller_cmd)
        self.assertEqual(r.returncode, 0, "launcher failed:\n" + r.describe() + "\n--- external ---\n" + ext[2])
        # The contract was printed: topics, types and QoS of the external controller.
        self.assertIn("external unit: controller of loop qbot", r.stderr)
        self.assertRegex(r.stderr, r"subscribe\s+ncs/qbot/measurement_q\s+type ncs::msg::QuantizedSignal")
        self.assertRegex(r.stderr, r"publish\s+ncs/qbot/command\s+type ncs::msg::Command")
        # No ncs-controller was started.
        self.assertFalse(os.path.exists(os.path.join(r.out, "logs", "controller_qbot.log")))
        sim = self.scratch.sub(name + "-sim")
        s = t.run_sim(SECTION5, sim, sets)
        self.assertEqual(s.returncode, 0, s.describe())
        c = t.compare_runs(r.out, sim)
        print(f"\n  {name}: lockstep Case II with the external controller vs ncs-sim: {c}", file=sys.stderr)
        self.assertFalse(c.problems, f"{name}: records differ in structure: {c}")
        self.assertLessEqual(c.max_diff, TOL, f"{name}: differs from ncs-sim: {c}")
        self.assertEqual(len(t.load(r.out, "qbot", "command")), 501)
        # Collect per topic: the units wrote their own files (local), the recorder the external
        # controller's (command, telemetry).
        with open(os.path.join(r.out, "scenario.resolved.yaml")) as f:
            self.assertIn("collect: local", f.read())
        return c

    def test_cyclone_controller_lockstep_equals_sim(self):
        require(CYCLONE_CONTROLLER)
        self.check_equals_sim("cyclone-lockstep", [CYCLONE_CONTROLLER])

    def test_cyclone_command_only_controller(self):
        # A controller must publish its command, nothing else: one without telemetry (a PID or an
        # MPC has no theta_hat, z or alpha_n) runs, the loop equals ncs-sim, and what needs the
        # telemetry is reported as not available with the reason instead of failing the run.
        require(CYCLONE_CONTROLLER)
        sets = ["clock.duration=5"]
        r, ext = self.run_with_external("command-only", SECTION5, sets, [CYCLONE_CONTROLLER, "--no-telemetry"])
        self.assertEqual(r.returncode, 0, "launcher failed:\n" + r.describe() + "\n--- external ---\n" + ext[2])
        self.assertRegex(r.stderr, r"publish\s+ncs/qbot/command\s+type ncs::msg::Command \(required\)")
        self.assertRegex(r.stderr, r"publish\s+ncs/qbot/telemetry\s+type ncs::msg::Telemetry \(optional\)")
        sim = self.scratch.sub("command-only-sim")
        s = t.run_sim(SECTION5, sim, sets)
        self.assertEqual(s.returncode, 0, s.describe())
        c = t.compare_runs(r.out, sim, signals=[x for x in t.SIGNALS if x != "telemetry"])
        print(f"\n  command-only: lockstep with a command-only external controller vs ncs-sim: {c}", file=sys.stderr)
        self.assertFalse(c.problems, str(c))
        self.assertLessEqual(c.max_diff, TOL, str(c))
        self.assertEqual(len(t.load(r.out, "qbot", "telemetry")), 0, "telemetry rows without a telemetry writer")
        loop = t.loop_summary(r.summary(), "qbot")
        self.assertIsNone(loop["final_theta_hat"])
        self.assertIn("publishes no telemetry", loop["not_available"]["final_theta_hat"])
        tel = loop["records"]["telemetry"]
        self.assertEqual((tel["rows"], tel["available"]), (0, False), tel)
        self.assertNotIn("missing", tel)
        # The controller that does publish telemetry gets its rows checked as before (no
        # "not available" when they are there): the other lockstep tests of this class.

    def test_cyclone_controller_one_loop_of_four_per_role(self):
        # layout per-role, 4 loops: ncs-controller serves three, the Cyclone controller the fourth;
        # every loop still equals ncs-sim.
        require(CYCLONE_CONTROLLER)
        scen, sets = t.scenario("multiloop.yaml"), ["clock.duration=2", "dds.layout=per-role"]
        out = self.scratch.sub("per-role")
        p = t.start_launcher(scen, out, sets + ["loops.fast0.controller.external=true"])
        ext = subprocess.Popen([CYCLONE_CONTROLLER, "--domain", str(wait_domain(p)), "--loop", "fast0"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            r = t.finish_launcher(p, timeout=180)
        finally:
            _, _, err = stop(ext)
        self.assertEqual(r.returncode, 0, r.describe() + "\n--- external ---\n" + err)
        self.assertIn("201 samples handled", err)
        sim = self.scratch.sub("per-role-sim")
        self.assertEqual(t.run_sim(scen, sim, sets).returncode, 0)
        c = t.compare_runs(r.out, sim)
        self.assertFalse(c.problems, str(c))
        self.assertLessEqual(c.max_diff, TOL, str(c))
        self.assertEqual(t.loops_of(r.out), ["back0", "back1", "fast0", "fast1"])

    def test_fastdds_controller_lockstep_equals_sim(self):
        require(FASTDDS_CONTROLLER)
        self.check_equals_sim("fastdds-lockstep", [FASTDDS_CONTROLLER])

    def test_cyclone_controller_realtime_converges(self):
        require(CYCLONE_CONTROLLER)
        self.check_realtime("cyclone-rt", CYCLONE_CONTROLLER)

    def test_fastdds_controller_realtime_converges(self):
        require(FASTDDS_CONTROLLER)
        self.check_realtime("fastdds-rt", FASTDDS_CONTROLLER)

    def check_realtime(self, name, exe):
        host = t.HostLock(exclusive=True)  # a 100 Hz loop: no lockstep run beside it
        self.host.release()
        host.acquire()
        try:
            r, ext = self.run_with_external(name, REALTIME, ["clock.duration=6"], [exe, "--realtime", "--period", "0.01"])
        finally:
            host.release()
            self.host.acquire()
        self.assertEqual(r.returncode, 0, "launcher failed:\n" + r.describe() + "\n--- external ---\n" + ext[2])
        loop = t.loop_summary(r.summary(), "qbot")
        print(f"\n  {name}: final error {loop['final_error']:.4f}, overshoot {loop['overshoot']:.4f}, "
              f"deadline misses {loop['deadline_misses']}", file=sys.stderr)
        self.assertLess(loop["final_error"], 0.03)
        self.assertLess(loop["overshoot"], 0.05)
        # The loop ran on (6 s at 100 Hz; the start takes a moment, more on a loaded host).
        self.assertGreater(len(t.load(r.out, "qbot", "command")), 300)

    def test_lost_external_unit(self):
        # The Cyclone controller leaves after 100 samples: the plant's step timeout stops the run,
        # naming the external unit.
        require(CYCLONE_CONTROLLER)
        r, ext = self.run_with_external("lost", SECTION5, ["clock.duration=20", "clock.step_timeout=2"],
                                        [CYCLONE_CONTROLLER, "--count", "100"])
        self.assertNotEqual(r.returncode, 0, r.describe())
        self.assertIn("no input for sample k = 100", r.stderr, r.describe())
        self.assertIn("the external unit controller stopped answering", r.stderr, r.describe())
        self.assertEqual(ext[0], 0, ext[2])
        self.assertEqual(t.run_processes(r.out), [], "processes of the run are left")

    def test_missing_external_unit(self):
        out = self.scratch.sub("missing")
        t0 = time.time()
        r = t.run_launcher(SECTION5, out, ["clock.duration=2", "clock.startup_timeout=3", EXTERNAL_CONTROLLER],
                           timeout=90)
        self.assertNotEqual(r.returncode, 0, r.describe())
        self.assertIn("external unit never appeared", r.stderr, r.describe())
        self.assertIn("controller of loop qbot", r.stderr)
        self.assertIn("subscribe ncs/qbot/measurement_q", r.stderr)
        self.assertIn("publish ncs/qbot/command", r.stderr)
        self.assertLess(time.time() - t0, 40)
        # Before the loop started: the plant published nothing.
        state = os.path.join(out, "qbot", "state.csv")
        self.assertTrue(not os.path.exists(state) or len(t.load(out, "qbot", "state")) == 0)
        self.assertEqual(t.run_processes(out), [], "processes of the run are left")

    def read_states(self, name, sets, reader_args):
        out = self.scratch.sub(name)
        p = t.start_launcher(SECTION5, out, ["clock.duration=5"] + sets)
        domain = wait_domain(p)
        rd = subprocess.run([CYCLONE_READER, "--domain", str(domain), "--loop", "qbot", "--count", "20",
                             "--timeout", "25"] + reader_args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, timeout=60)
        r = t.finish_launcher(p, timeout=180)
        return r, rd

    def test_cyclone_reader_reads_live_states(self):
        require(CYCLONE_READER)
        # Slower steps (the recorder observes, the plant waits for it) keep the run alive long
        # enough for the reader to match and read 20 states.
        r, rd = self.read_states("reader", ["clock.duration=20", "recording.collect=observer"], [])
        self.assertEqual(r.returncode, 0, r.describe())
        self.assertEqual(rd.returncode, 0, rd.stderr)
        rows = [list(map(float, l.split(","))) for l in rd.stdout.splitlines() if l.strip()]
        self.assertEqual(len(rows), 20, rd.stdout)
        state = t.load(r.out, "qbot", "state")
        by_k = {int(row[0]): row for row in state.rows}
        ix = [state.header.index(c) for c in ("t", "x1", "x2")]
        for row in rows:
            ref = by_k[int(row[0])]
            self.assertEqual(row[1:], [ref[i] for i in ix], f"k = {int(row[0])}")

    def readers_against_one_run(self, name, sets, positive_args, negative_args, positive_env=None):
        """One real-time run (15 s of wall-clock time, whatever the machine's load) and two readers
        started together against it: the positive one must read 20 states, the negative one must
        read none and end by its own timeout (its message), while the run is still going: so that
        it heard nothing because nothing was there for it, not because the run had ended."""
        out = self.scratch.sub(name)
        p = t.start_launcher(REALTIME, out, ["clock.duration=15"] + sets)
        try:
            domain = wait_domain(p)
            base = [CYCLONE_READER, "--domain", str(domain), "--loop", "qbot"]
            pos = subprocess.Popen(base + ["--count", "20", "--timeout", "12"] + positive_args, stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True, env=dict(os.environ, **(positive_env or {})))
            neg = subprocess.Popen(base + ["--count", "20", "--timeout", "6"] + negative_args, stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True)
            pos_out, pos_err = pos.communicate(timeout=60)
            neg_out, neg_err = neg.communicate(timeout=60)
            run_alive = p.poll() is None  # the negative reader ended before the run did
        finally:
            r = t.finish_launcher(p, timeout=180)
        self.assertEqual(r.returncode, 0, r.describe())
        self.assertEqual(pos.returncode, 0, pos_err)
        self.assertEqual(len(pos_out.splitlines()), 20, pos_out)
        self.assertTrue(run_alive, "the run ended before the negative reader's timeout: its silence proves nothing")
        self.assertEqual(neg.returncode, 1, neg_err)
        self.assertEqual(neg_out, "", "the negative reader got states")
        self.assertIn("cyclone reader: timeout: 0 of 20 samples within 6 s", neg_err)
        return pos_err, neg_err

    def test_ros2_names_seen_by_foreign_reader(self):
        # Under dds.ros2_names the states are on rt/ncs/qbot/state, and the plain name is silent.
        require(CYCLONE_READER)
        pos_err, _ = self.readers_against_one_run("ros2", ["dds.ros2_names=true"], ["--ros2-names"], [])
        self.assertIn("rt/ncs/qbot/state", pos_err)

    def test_ros2_names_external_controllers(self):
        # Both example controllers close the loop under the ROS 2 names (topics and types).
        for name, exe in (("ros2-cyclone", CYCLONE_CONTROLLER), ("ros2-fastdds", FASTDDS_CONTROLLER)):
            require(exe)
            r, ext = self.run_with_external(name, SECTION5, ["clock.duration=1", "dds.ros2_names=true"],
                                            [exe, "--ros2-names"])
            self.assertEqual(r.returncode, 0, r.describe() + "\n--- external ---\n" + ext[2])
            self.assertIn("subscribe rt/ncs/qbot/measurement_q", " ".join(r.stderr.split()))
            self.assertIn("type ncs::msg::dds_::QuantizedSignal_", r.stderr)
            self.assertEqual(len(t.load(r.out, "qbot", "command")), 101)

    def test_profiles_file_is_honoured(self):
        # The shipped loopback profile as the run's participant profile: the run works.
        profile = os.path.join(t.ROOT, "common", "profiles", "ncs_loopback.xml")
        out = self.scratch.sub("profile-ok")
        r = t.run_launcher(SECTION5, out, ["clock.duration=1", f"dds.profiles_file={profile}"], timeout=120)
        self.assertEqual(r.returncode, 0, r.describe())
        self.assertEqual(len(t.load(out, "qbot", "state")), 101)
        # A loopback profile with another port base (7000 instead of 7400): the run still works,
        # but a foreign reader on the standard RTPS ports no longer finds it: the file, not
        # dds.transport (loopback, port base 7400), made the participants.
        port_profile = self.scratch.sub("port7000.xml")
        with open(profile) as f:
            text = f.read()
        self.assertIn("<rtps>", text)
        with open(port_profile, "w") as f:
            f.write(text.replace("<rtps>", "<rtps><port><portBase>7000</portBase></port>", 1))
        # A Cyclone reader on port base 7000 hears the run, one on the standard ports does not.
        require(CYCLONE_READER)
        uri = LOOPBACK_CYCLONE.replace("<Discovery>", "<Discovery><Ports><Base>7000</Base></Ports>", 1)
        self.readers_against_one_run("profile-port7000", [f"dds.profiles_file={port_profile}"], [], [],
                                     positive_env={"CYCLONEDDS_URI": uri})
        # A missing file is refused before anything starts, naming the field.
        r = t.run_launcher(SECTION5, self.scratch.sub("profile-missing"), ["dds.profiles_file=/nonexistent/p.xml"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("profiles_file", r.stderr)
        self.assertIn("does not exist", r.stderr)


if __name__ == "__main__":
    unittest.main(verbosity=2)
