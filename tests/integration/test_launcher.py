"""The launcher (tools/ncs run): validation before anything starts, --set overrides, Ctrl-C, and
the clean-up of processes and Fast DDS shared-memory files.

  - a bad scenario (unknown key, wrong type, delta = 1.5, unknown expression variable, a bad
    --set) is refused with a message naming the file, the YAML path of the field and what was
    expected; exit status non-zero; no unit process is started and no logs folder is created;
  - --set reaches every process: a run with overrides equals ncs-sim with the same overrides and
    differs from ncs-sim without them;
  - `ncs compare` (and so `ncs main`): compare.md names each variant's scenario as it ran, the
    scenario's name with that variant's overrides (and the common ones), not the file's name alone;
  - SIGINT to the launcher alone, and to its whole process group (a terminal's Ctrl-C), stops
    the run: exit status 130, no process of the run left, none of its /dev/shm files left;
  - a normal run leaves none of its /dev/shm files behind;
  - `ncs clean-shm` (and so the final clean-up of any other run on the host) during a live run
    leaves that run intact: it used to delete the `fastrtps_<segment>_el` lock files of live
    participants, which made every peer's Fast DDS watchdog remove their segments and broke the
    run's shared-memory traffic (the recorder never saw the end of the run).
"""
import json
import os
import re
import signal
import subprocess
import sys
import time
import tempfile
import unittest

import yaml

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402
from ncslib import procs  # noqa: E402  (ncs_testlib puts tools/ on the path)

GOOD = """\
name: launcher-test
clock: {mode: lockstep, period: 0.01, duration: 1.0}
loops:
  - name: qbot
    plant: {model: qbot, theta: [0.1], x0: [0.0, 0.0]}
    uplink: {quantizer: {kind: logarithmic, delta: 0.06, y_min: 0.04}}
    controller: {c: [1.5, 0.9], gamma: 0.1, L_theta: 0.2, theta_hat0: [0.0], setpoint: 1.0}
    downlink: {quantizer: {kind: logarithmic, delta: 0.06, y_min: 0.08}}
"""
THIRD = """\
name: launcher-test-3
clock: {mode: lockstep, period: 0.01, duration: 1.0}
loops:
  - name: third
    plant: {model: nth-order, order: 3, psi: "-x1 + 0.5*sin(x2)", phi: ["sin(x1)", "cos(x1)*sat(x4)"],
            theta: [0.5, -0.3]}
    controller: {c: [3, 3, 3], gamma: 5.0, L_theta: 1.0, setpoint: 0.5}
"""


class BadScenarios(t.RunTestCase):
    """Each case: (file text, --set list, regexes the error must match)."""
    SCRATCH = "launcher-bad"

    CASES = {
        "unknown_key": (GOOD.replace("gamma: 0.1", "gamma: 0.1, gain: 2"), [],
                        [r"loops\[0\]\.controller\.gain", r"unknown key", r"expected one of: .*gamma"]),
        "wrong_type": (GOOD.replace("period: 0.01", "period: fast"), [],
                       [r"clock\.period", r"expected a number, got 'fast'"]),
        "delta_1_5": (GOOD.replace("delta: 0.06, y_min: 0.04", "delta: 1.5, y_min: 0.04"), [],
                      [r"loops\[0\]\.uplink\.quantizer", r"delta", r"0 < delta < 1", r"1\.5"]),
        "unknown_variable": (THIRD, [], [r"loops\[0\]\.plant", r"phi\[1\]", r"x4", r"x1\.\.x3"]),
        "bad_override": (GOOD, ["loops.*.downlink.quantizer.delta=1.5"],
                         [r"loops\[0\]\.downlink\.quantizer", r"delta", r"0 < delta < 1"]),
    }


    def check_refused(self, name):
        text, sets, patterns = self.CASES[name]
        path = self.scratch.sub(f"{name}.yaml")
        with open(path, "w") as f:
            f.write(text)
        out = self.scratch.sub(f"{name}-out")
        p = t.start_launcher(path, out, sets)
        started = set()
        while p.poll() is None:  # watch for any unit process of this run while the launcher lives
            started |= {os.path.basename(a[0]) for _, a in t.run_processes(out)}
            time.sleep(0.01)
        r = t.finish_launcher(p, track_shm=False)
        print(f"\n  {name}: {r.stderr.strip().splitlines()[-1] if r.stderr.strip() else '(no message)'}",
              file=sys.stderr)
        self.assertNotEqual(r.returncode, 0, r.describe())
        self.assertIn(path, r.stderr, "the message must name the file")
        for pat in patterns:
            self.assertRegex(r.stderr, pat)
        self.assertNotIn("Traceback", r.stderr)
        # Only the validator (ncs-check) may have run; no unit of the loop, no recorder.
        self.assertLessEqual(started, {"ncs-check"}, f"processes started for a bad scenario: {started}")
        self.assertFalse(os.path.exists(os.path.join(out, "logs")), "logs folder created for a bad scenario")
        self.assertFalse(os.path.exists(os.path.join(out, "summary.json")))

    def test_unknown_key(self):
        self.check_refused("unknown_key")

    def test_wrong_type(self):
        self.check_refused("wrong_type")

    def test_delta_out_of_range(self):
        self.check_refused("delta_1_5")

    def test_unknown_expression_variable(self):
        self.check_refused("unknown_variable")

    def test_bad_override(self):
        self.check_refused("bad_override")

    def test_good_file_is_accepted(self):
        # The control case: the same text unchanged runs (so the refusals above are about the fault).
        path = self.scratch.sub("good.yaml")
        with open(path, "w") as f:
            f.write(GOOD)
        r = t.run_launcher(path, self.scratch.sub("good-out"))
        self.assertEqual(r.returncode, 0, r.describe())
        self.assertEqual(len(t.load(r.out, "qbot", "state")), 101)


class Overrides(t.RunTestCase):
    SCRATCH = "launcher-set"

    def test_set_reaches_every_process(self):
        scenario = t.scenario("section5.yaml")
        sets = ["clock.duration=3", "loops.qbot.controller.setpoint=0.5", "loops.*.uplink.quantizer.delta=0.1",
                "loops.*.plant.x0=[0.2, 0]"]
        out = self.scratch.sub("run")
        r = t.run_launcher(scenario, out, sets)
        self.assertEqual(r.returncode, 0, r.describe())
        # The resolved scenario every process loaded carries the overrides.
        with open(os.path.join(out, "scenario.resolved.yaml")) as f:
            loop = yaml.safe_load(f)["loops"][0]
        self.assertEqual(loop["controller"]["setpoint"], 0.5)
        self.assertEqual(loop["uplink"]["quantizer"]["delta"], 0.1)
        self.assertEqual(loop["downlink"]["quantizer"]["delta"], 0.06)  # untouched
        self.assertEqual(loop["plant"]["x0"], [0.2, 0])
        self.assertRegex(r.stderr, r"\b3(\.0)? s, domain")
        # 3 s at 10 ms, starting at x = 0.2.
        state = t.load(out, "qbot", "state")
        self.assertEqual(len(state), 301)
        self.assertEqual(state.col("x1")[0], 0.2)
        # Equal to the reference with the same overrides...
        same = self.scratch.sub("sim-same")
        self.assertEqual(t.run_sim(scenario, same, sets).returncode, 0)
        c = t.compare_runs(out, same)
        self.assertTrue(c.ok(1e-9), str(c))
        # ... and not to the reference with any one of them left out (each one acted).
        for i, left_out in enumerate(sets[1:]):
            other = self.scratch.sub(f"sim-without-{i}")
            self.assertEqual(t.run_sim(scenario, other, [s for s in sets if s != left_out]).returncode, 0)
            c = t.compare_runs(out, other)
            self.assertGreater(c.max_diff, 1e-6, f"--set {left_out} had no effect: {c}")
        self.assertLess(abs(t.loop_summary(r.summary(), "qbot")["final_x1"] - 0.5), 0.1)
        self.check_wall(r, out, state)

    def check_wall(self, r, out, state):
        """wall.json: start-up, loop and shut-down add up to no more than the launcher's run as this
        test saw it, and the loop is the plant's own first-to-last stamps of state.csv."""
        with open(os.path.join(out, "wall.json")) as f:
            w = json.load(f)
        self.assertEqual(w["steps"], 301)
        for part in ("startup_s", "loop_s", "shutdown_s"):
            self.assertGreater(w[part], 0.0, part)
        send = state.col("send_ns")
        self.assertAlmostEqual(w["loop_s"], (send[-1] - send[0]) * 1e-9, places=6)
        self.assertLessEqual(w["startup_s"] + w["loop_s"] + w["shutdown_s"], r.seconds)


class ThePlanIsEveryProcess(t.RunTestCase):
    """ncs-check emits the whole process plan (every process, its program and arguments, the peers
    it waits for), and the launcher starts exactly what it says."""
    SCRATCH = "launcher-plan"

    def plan(self, scenario, sets=()):
        cmd = [os.path.join(t.BIN, "ncs-check"), t.scenario(scenario)] + [a for x in sets for a in ("--set", x)]
        p = subprocess.run(cmd, capture_output=True, text=True, env=t.env())
        self.assertEqual(p.returncode, 0, p.stderr)
        return json.loads(p.stdout)["processes"]

    def test_check_emits_every_process(self):
        middle = ["sensor", "uplink", "controller", "downlink", "actuator"]
        plan = self.plan("section5.yaml")
        self.assertEqual([p["name"] for p in plan], ["recorder"] + [f"{r}/qbot" for r in middle] + ["plant/qbot"])
        self.assertEqual(plan[-1]["waits_for"], middle + ["recorder"])
        self.assertEqual(plan[2]["argv"], ["@bin:ncs-channel", "@common", "--loop", "qbot", "--role", "uplink"])
        # An external controller is the user's program: not in the plan, not waited for on heartbeats.
        plan = self.plan("section5.yaml", ["loops.qbot.controller.external=true", "recording.enabled=false"])
        self.assertNotIn("controller/qbot", [p["name"] for p in plan])
        self.assertEqual(plan[-1]["waits_for"], ["sensor", "uplink", "downlink", "actuator"])
        # A bridge on the simulated base: the base first, the bridge under its guard on the base's link.
        plan = self.plan("section5_bridge.yaml")
        self.assertEqual(plan[0]["name"], "kobuki-sim/qbot")
        self.assertEqual(plan[0]["wait_for_path"], "/tmp/ncs-kobuki-{domain}-qbot")
        bridge = plan[-1]
        self.assertEqual((bridge["name"], bridge["kind"]), ("bridge/qbot", "plant"))
        argv = bridge["argv"]
        self.assertEqual(argv[:3], ["@bin:ncs-bridge-guard", "--device", "/tmp/ncs-kobuki-{domain}-qbot"])
        self.assertEqual(argv[argv.index("--") + 1:argv.index("--") + 3], ["@bin:ncs-bridge", "@common"])
        self.assertEqual(argv[-2:], ["--set", "loops.qbot.bridge.device=/tmp/ncs-kobuki-{domain}-qbot"])
        # One process per role for every loop, and one plant.
        plan = self.plan("multiloop.yaml", ["dds.layout=per-role"])
        self.assertEqual([p["name"] for p in plan], ["recorder"] + middle + ["plant"])
        self.assertIn("--all-loops", plan[1]["argv"])
        # A shared medium has its process; a discovery server comes before every participant.
        self.assertIn("medium/bus", [p["name"] for p in self.plan("shared_bus.yaml")])
        plan = self.plan("section5.yaml", ["dds.transport=discovery-server", "dds.security.enabled=false"])
        self.assertEqual(plan[0]["name"], "discovery-server")
        self.assertEqual(plan[0]["fallback_argv"][:2], ["@program:fastdds", "discovery"])

    def test_the_run_starts_the_plan(self):
        out = self.scratch.sub("run")
        r = t.run_launcher(t.scenario("section5_bridge.yaml"), out, ["clock.duration=0.5"])
        self.assertEqual(r.returncode, 0, r.describe())
        plan = self.plan("section5_bridge.yaml", ["clock.duration=0.5"])
        logs = sorted(os.listdir(os.path.join(out, "logs")))
        self.assertEqual(logs, sorted(p["name"].replace("/", "_") + ".log" for p in plan))
        with open(os.path.join(out, "logs", "bridge_qbot.log")) as f:
            started = f.readline().split()[1:]
        m = re.search(r"domain (\d+)", r.stderr)
        self.assertIsNotNone(m, r.stderr)
        common = ["--scenario", os.path.join(out, "scenario.resolved.yaml"), "--domain", m.group(1), "--out", out]
        want = []
        for a in plan[-1]["argv"]:
            want += common if a == "@common" else [os.path.join(t.BIN, a[5:]) if a.startswith("@bin:") else
                                                   a.replace("{domain}", m.group(1))]
        self.assertEqual(started, want)


FAILURE_LINE = re.compile(r"^ncs: (\S+)(?: \(pid \d+ under pid \d+\))? (failed \(.*|stopped answering.*)$", re.M)


def stopped_now(pid):
    """The process is in state T (stopped) now (the launcher's own reading of /proc/PID/stat)."""
    return (procs.process_state(pid) or "").startswith("T ")


class CompareNamesTheScenarioAsRun(t.RunTestCase):
    """compare.md's "Runs" list: a variant's line names its scenario with the overrides it ran with.
    (It named the file's scenario alone, so Case I of `ncs main` read "scenario section5-case2".)"""
    SCRATCH = "launcher-compare"
    VARIANTS = {"plain": [], "unq": ["loops.*.uplink.quantizer.kind=none", "loops.*.downlink.quantizer.kind=none"],
                "slow": ["loops.qbot.controller.gamma=0.05"]}

    def compare(self, tag, extra=()):
        path = self.scratch.sub(f"{tag}.yaml")
        with open(path, "w") as f:
            f.write(GOOD)
        out = self.scratch.sub(f"{tag}-out")
        cmd = [t.PYTHON, t.LAUNCHER, "compare", path, "--out", out, "--quiet", "--set", "clock.duration=0.5"]
        for name, sets in self.VARIANTS.items():
            cmd += ["--variant", f"{name}:" + ",".join(sets)]
        p = subprocess.run(cmd + list(extra), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           env=t.env(), timeout=300)
        self.assertEqual(p.returncode, 0, p.stderr[-4000:])
        with open(os.path.join(out, "compare.md")) as f:
            text = f.read()
        line = re.compile(r"^- \*\*([^*]+)\*\*: `[^`]*` \(scenario (.*)\)$", re.M)
        runs = {m.group(1): m.group(2) for m in line.finditer(text)}
        self.assertEqual(sorted(runs), sorted(self.VARIANTS), text)
        for name, sets in self.VARIANTS.items():
            as_run = " ".join(f"--set {s}" for s in ["clock.duration=0.5"] + sets)
            self.assertTrue(runs[name].startswith(f"launcher-test with `{as_run}`, mode "),
                            f"variant {name}: the scenario as run is launcher-test with {as_run}, compare.md says: "
                            f"{runs[name]}")
        self.assertRegex(p.stderr.strip(), r"(^|\n)ncs: compare took .* in all$")
        return out

    def test_emulator_variants(self):
        self.compare("dds")

    def test_sim_variants(self):
        self.compare("sim", ["--sim"])


class StoppedPeerIsTheCause(t.RunTestCase):
    """A stopped process (SIGSTOP) holds the middleware's shared-memory locks; a peer that waits
    on one aborts (Fast DDS: "Interprocess mutex timeout", SIGABRT) before the stopped one's
    silence counts as a hang. Seen in CI: the launcher blamed the aborted peer. It must blame the
    stopped process; the negative control (the same abort, nobody stopped) blames the peer."""
    SCRATCH = "launcher-stopped"

    def run_with(self, name, stop_downlink):
        out = self.scratch.sub(name)
        p = t.start_launcher(t.scenario("section5.yaml"), out, ["clock.duration=600"])
        try:
            t.wait_for_processes(out, ["ncs-channel", "ncs-actuator"])
            deadline = time.time() + 60
            while time.time() < deadline:  # the loop runs: every unit has reported alive
                try:
                    with open(os.path.join(out, "progress.json")) as f:
                        if min(json.load(f)["loops"].values()) > 0.5:
                            break
                except (OSError, ValueError, KeyError):
                    pass
                time.sleep(0.05)
            procs = t.run_processes(out)
            downlink = next(pid for pid, argv in procs if "downlink" in argv)
            actuator = next(pid for pid, argv in procs if os.path.basename(argv[0]) == "ncs-actuator")
            if stop_downlink:
                os.kill(downlink, signal.SIGSTOP)
                deadline = time.time() + 30
                while not stopped_now(downlink) and time.time() < deadline:  # the kernel stopped it
                    time.sleep(0.01)
                self.assertTrue(stopped_now(downlink), "the downlink did not stop on SIGSTOP")
            os.kill(actuator, signal.SIGABRT)
            r = t.finish_launcher(p, timeout=60)
        finally:
            if p.poll() is None:
                p.kill()
        left = t.run_processes(out)
        for pid, _ in left:
            for sig in (signal.SIGKILL, signal.SIGCONT):
                try:
                    os.kill(pid, sig)
                except OSError:
                    pass
        self.assertEqual(left, [], "processes of the run left behind")
        self.assertNotEqual(r.returncode, 0, r.describe())
        m = FAILURE_LINE.search(r.stderr)
        self.assertIsNotNone(m, r.describe())
        return r, m

    def test_the_stopped_process_is_blamed(self):
        r, m = self.run_with("stopped", stop_downlink=True)
        self.assertEqual(m.group(1), "downlink/qbot", m.group(0))
        self.assertIn("stopped answering", m.group(0))
        self.assertIn("meanwhile actuator/qbot: killed by signal SIGABRT", r.stderr)
        self.assertTrue(r.summary()["reason"].startswith("downlink/qbot stopped answering"), r.summary()["reason"])

    def test_negative_control_nobody_stopped_blames_the_aborted_peer(self):
        _, m = self.run_with("aborted", stop_downlink=False)
        self.assertEqual(m.group(1), "actuator/qbot", m.group(0))
        self.assertIn("SIGABRT", m.group(0))


class BuildStamp(unittest.TestCase):
    """The launcher skips asking make when the tree's fingerprint is the one of the last build: any
    edited, added or removed source file must change it; files of build folders must not."""

    def test_fingerprint_follows_the_tree(self):
        from ncslib.bootstrap import tree_fingerprint
        with tempfile.TemporaryDirectory() as root:
            os.makedirs(os.path.join(root, "common"))
            os.makedirs(os.path.join(root, "build", "bin"))
            src = os.path.join(root, "common", "a.cpp")
            with open(src, "w") as f:
                f.write("int a;\n")
            seen = [tree_fingerprint(root)]
            with open(os.path.join(root, "build", "bin", "ncs-x"), "w") as f:
                f.write("built")
            self.assertEqual(tree_fingerprint(root), seen[-1], "a file of the build folder changed it")
            os.utime(src, ns=(1, 1))
            seen.append(tree_fingerprint(root))
            with open(os.path.join(root, "common", "b.hpp"), "w") as f:
                f.write("")
            seen.append(tree_fingerprint(root))
            os.remove(src)
            seen.append(tree_fingerprint(root))
            self.assertEqual(len(set(seen)), 4, "an edit, an added file or a removed one went unnoticed")


class BuildOutput(unittest.TestCase):
    """What a newcomer sees of the build: make's progress as it goes (not minutes of silence), `ncs
    main` building the programs of its runs only, and the command's total time at the end."""

    MAKE = ["[  1%] Generating ncs.cxx", "[  2%] Building CXX object idl/CMakeFiles/ncs_idl.dir/ncs.cxx.o",
            "/usr/include/x.h:1: warning: something"] + \
           [f"[{p:3d}%] Building CXX object common/CMakeFiles/ncs_core.dir/__/channel/f{p}.cpp.o"
            for p in range(3, 99)] + \
           ["[ 99%] Linking CXX executable ../bin/ncs-plant", "[100%] Built target ncs-plant"]

    def test_progress_of_a_build_that_is_not_on_a_terminal(self):
        import io
        from ncslib.bootstrap import Progress
        err = io.StringIO()
        p = Progress("everything", stream=err)
        for line in self.MAKE:
            p.line(line + "\n")
        shown = [int(m.group(1)) for m in re.finditer(r"^ncs: building everything \[\s*(\d+)%\]", err.getvalue(), re.M)]
        self.assertGreaterEqual(len(shown), 10, err.getvalue())
        self.assertLessEqual(len(shown), 25, f"one line per 5 % at most: {err.getvalue()}")
        self.assertEqual(shown, sorted(shown))
        self.assertGreaterEqual(shown[-1], 95)
        self.assertIn("compiling channel/f6.cpp", err.getvalue())
        self.assertNotIn("warning", err.getvalue())

    def test_main_builds_every_program_of_a_section5_run(self):
        """The target `ncs main` builds on a stale tree (MAIN_TARGETS: ncs-main-programs of the top
        CMakeLists.txt) holds every program the plan of scenarios/section5.yaml starts, with the
        plant and the recorder, and names only programs the build makes."""
        from ncslib.bootstrap import MAIN_TARGETS
        with open(os.path.join(t.ROOT, "CMakeLists.txt")) as f:
            m = re.search(r"add_dependencies\(ncs-main-programs\s+([^)]*)\)", f.read())
        self.assertIsNotNone(m, "no add_dependencies(ncs-main-programs ...) in CMakeLists.txt")
        self.assertEqual(MAIN_TARGETS, ("ncs-main-programs",))
        programs = set(m.group(1).split())
        with tempfile.TemporaryDirectory() as tmp:
            p = subprocess.run([os.path.join(t.BIN, "ncs-check"), t.scenario("section5.yaml"), "--resolved",
                                os.path.join(tmp, "r.yaml")], capture_output=True, text=True, env=t.env())
        self.assertEqual(p.returncode, 0, p.stderr)
        info = json.loads(p.stdout)
        needed = {a[5:] for p in info["processes"] for a in p["argv"] if a.startswith("@bin:")}
        needed |= {"ncs-record", "ncs-check", "ncs-bounds", "ncs-summarize"}
        self.assertEqual(sorted(needed - programs), [], "programs of a Section V run that ncs main would not build")
        self.assertEqual(sorted(x for x in programs if not os.access(os.path.join(t.BIN, x), os.X_OK)), [])

    def test_the_total_time_closes_the_output(self):
        p = subprocess.run([t.PYTHON, t.LAUNCHER, "build"], capture_output=True, text=True, env=t.env(), timeout=60)
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertRegex(p.stderr.strip().splitlines()[-1], r"^ncs: build took \d+(\.\d)? s in all$")


class StopAndCleanUp(t.RunTestCase):
    SCRATCH = "launcher-stop"

    def wait_running(self, p, out, t_sim=0.5, timeout=60):
        deadline = time.time() + timeout
        while time.time() < deadline:
            self.assertIsNone(p.poll(), "the launcher ended before it was interrupted")
            p.ncs_shm |= t.shm_mapped_by(t.run_processes(out))
            try:
                with open(os.path.join(out, "progress.json")) as f:
                    ts = list(json.load(f)["loops"].values())
                if ts and min(ts) >= t_sim:
                    return
            except (OSError, ValueError, KeyError):
                pass
            time.sleep(0.05)
        self.fail(f"the run in {out} did not start within {timeout} s")

    def assert_nothing_left(self, r, procs_seen):
        self.assertEqual(t.wait_gone([pid for pid, _ in procs_seen], 5.0), [], "processes of the run still alive")
        self.assertEqual(t.run_processes(r.out), [])
        self.assertTrue(r.owned_shm, "no shared-memory file of the run was seen (tracking broken?)")
        left = sorted(f for f in r.owned_shm if os.path.exists(os.path.join("/dev/shm", f)))
        self.assertEqual(left, [], f"shared-memory files of the run left in /dev/shm ({len(r.owned_shm)} seen)")

    def interrupt(self, name, group):
        out = self.scratch.sub(name)
        p = t.start_launcher(t.scenario("section5_realtime.yaml"), out, ["clock.duration=60"], new_session=group)
        try:
            self.wait_running(p, out)
            procs = t.run_processes(out)
            self.assertGreaterEqual(len(procs), 7, procs)  # 6 units and the recorder
            if group:
                os.killpg(p.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
            else:
                p.send_signal(signal.SIGINT)
            t0 = time.time()
            r = t.finish_launcher(p, timeout=60)
            took = time.time() - t0
        finally:
            if p.poll() is None:
                p.kill()
        print(f"\n  {name}: exit {r.returncode} {took:.1f} s after SIGINT; {len(procs)} processes, "
              f"{len(r.owned_shm)} shm files tracked", file=sys.stderr)
        self.assertEqual(r.returncode, 130, r.describe())
        self.assertIn("interrupted", r.stderr)
        self.assertNotIn("Traceback", r.stderr)
        self.assertLess(took, 30.0, "the launcher did not stop the run promptly")
        self.assert_nothing_left(r, procs)

    def test_sigint_to_launcher(self):
        self.interrupt("sigint", group=False)

    def test_ctrl_c_to_process_group(self):
        self.interrupt("ctrl-c", group=True)

    def test_run_leaves_no_shm(self):
        out = self.scratch.sub("clean")
        p = t.start_launcher(t.scenario("section5.yaml"), out, ["clock.duration=2"])
        procs = set()
        while p.poll() is None:
            procs |= set((pid, tuple(a)) for pid, a in t.run_processes(out))
            p.ncs_shm |= t.shm_mapped_by(t.run_processes(out))
            time.sleep(0.05)
        r = t.finish_launcher(p)
        self.assertEqual(r.returncode, 0, r.describe())
        print(f"\n  clean run: {len(r.owned_shm)} shm files tracked", file=sys.stderr)
        self.assert_nothing_left(r, procs)

    def test_clean_shm_spares_a_live_run(self):
        out = self.scratch.sub("live")
        p = t.start_launcher(t.scenario("section5_realtime.yaml"), out, ["clock.duration=7"])
        cleanups = 0
        try:
            self.wait_running(p, out, t_sim=0.2)
            # Keep cleaning while the run goes on (Fast DDS checks its peers' locks every 5 s).
            while p.poll() is None:
                c = subprocess.run([t.PYTHON, t.LAUNCHER, "clean-shm"], stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True, env=t.env(), timeout=60)
                self.assertEqual(c.returncode, 0, c.stdout)
                cleanups += 1
                p.ncs_shm |= t.shm_mapped_by(t.run_processes(out))
                time.sleep(0.2)
            r = t.finish_launcher(p)
        finally:
            if p.poll() is None:
                p.kill()
        print(f"\n  clean-shm x{cleanups} during a run: exit {r.returncode} after {r.seconds:.1f} s", file=sys.stderr)
        self.assertGreaterEqual(cleanups, 1)  # each pass scans /proc: few fit in a run on a busy host
        self.assertEqual(r.returncode, 0, r.describe())
        loop = t.loop_summary(r.summary(), "qbot")
        # The recorder heard every unit finish, and the final channel reports arrived.
        self.assertEqual({role: p["state"] for role, p in loop["processes"].items()},
                         {role: 3 for role in ("plant", "sensor", "uplink", "controller", "downlink", "actuator")})
        # Every state the recorder recorded went through the uplink, and the uplink's final report
        # (sent at its end) counts them all: not a number of periods, which depends on the load.
        self.assertEqual(loop["records_lost"], 0, "the recorder lost rows: the count below is not comparable")
        self.assertGreater(loop["samples"], 0)
        self.assertEqual(loop["uplink"]["samples"], loop["samples"], "the uplink's final report is not its last")


if __name__ == "__main__":
    unittest.main(verbosity=2)
