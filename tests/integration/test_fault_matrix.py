"""Fault matrix: every role of a loop is killed (SIGKILL), stopped (SIGSTOP) or terminated
(SIGTERM) at a random time of a running loop, in lockstep and in real time, and with the QBot
bridge (ncs-bridge-guard, the Kobuki base simulator on a pseudo-terminal); and with both channels
on a shared medium, its process (ncs-medium), in lockstep and with the bridge:

  - the launcher exits non-zero, naming the role and the fault, within the bound: 3 s in real
    time, clock.step_timeout + 1 s in lockstep;
  - no process of the run and none of its /dev/shm files is left;
  - with the bridge, the base receives zero speed within 0.3 s of a fault on the control path
    (within 0.3 s of the launcher's detection for the recorder, which is not on it), nothing
    but zero after that, and zero speed for at least 1 s when the bridge itself dies.

The seed of the random fault times is printed (NCS_FAULT_SEED=N repeats a run), and so is the
whole matrix as a table. NCS_FAULT_ONLY=mode:role:fault[,...] runs a part of it.
"""
import os
import random
import signal
import sys
import time
import unittest

import ncs_testlib as t

STEP_TIMEOUT = 5.0  # the scenarios' clock.step_timeout (the default)
ON_BUS = ["networks.bus.mac=fifo", "loops.*.uplink.network.medium=bus", "loops.*.downlink.network.medium=bus"]
MODES = {
    # mode: (scenario, overrides, roles)
    "lockstep": ("section5.yaml", ["clock.duration=200"],
                 ["plant", "sensor", "uplink", "controller", "downlink", "actuator", "recorder"]),
    "realtime": ("section5_realtime.yaml", ["clock.duration=30"],
                 ["plant", "sensor", "uplink", "controller", "downlink", "actuator", "recorder"]),
    "bridge": ("section5_bridge.yaml", ["clock.duration=30", "recording.transient=5"],
               ["bridge", "sensor", "uplink", "controller", "downlink", "actuator", "recorder"]),
    # Both channels on a shared medium (docs/NETWORKS.md): its process is on the control path too.
    "lockstep+medium": ("section5.yaml", ["clock.duration=200"] + ON_BUS, ["medium"]),
    "bridge+medium": ("section5_bridge.yaml", ["clock.duration=30", "recording.transient=5"] + ON_BUS, ["medium"]),
}
FAULTS = {"SIGKILL": signal.SIGKILL, "SIGSTOP": signal.SIGSTOP, "SIGTERM": signal.SIGTERM}
EXE = {"plant": "ncs-plant", "sensor": "ncs-sensor", "controller": "ncs-controller", "actuator": "ncs-actuator",
       "recorder": "ncs-record", "bridge": "ncs-bridge", "uplink": "ncs-channel", "downlink": "ncs-channel",
       "medium": "ncs-medium"}
# What the launcher's message must say of each fault.
FAULT_WORDS = {"SIGKILL": ("SIGKILL",), "SIGSTOP": ("SIGSTOP", "stopped answering", "hung"), "SIGTERM": ("SIGTERM",)}

SEED = int(os.environ.get("NCS_FAULT_SEED", str(int(time.time()) % 100000)))
RESULTS = []


def target_pid(out, role):
    for pid, argv in t.run_processes(out):
        if os.path.basename(argv[0]) != EXE[role]:
            continue
        if role in ("uplink", "downlink") and role not in argv:
            continue
        return pid
    return None


commands = t.kobuki_commands


class FaultMatrix(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.scratch = t.Scratch("faults")
        cls.lock = t.HostLock(exclusive=True).acquire()  # wall-clock bounds: alone on the host
        cls.rng = random.Random(SEED)
        print(f"\nfault matrix seed {SEED} (NCS_FAULT_SEED={SEED} repeats the fault times)", file=sys.stderr)

    @classmethod
    def tearDownClass(cls):
        cls.lock.release()
        cls.scratch.cleanup()
        if RESULTS:
            lines = ["| mode | role | fault | at [s] | launcher exit after [s] | bound [s] | exit | base after fault |",
                     "|---|---|---|---|---|---|---|---|"]
            lines += ["| " + " | ".join(str(x) for x in r) + " |" for r in RESULTS]
            print("\n" + "\n".join(lines), file=sys.stderr)
            try:  # also kept in the build folder (ctest shows a passing test's output only with -V)
                with open(os.path.join(t.BUILD, "fault_matrix.md"), "w") as f:
                    f.write(f"seed {SEED}\n\n" + "\n".join(lines) + "\n")
            except OSError:
                pass

    def run_case(self, mode, role, fault):
        only = os.environ.get("NCS_FAULT_ONLY")
        if only and f"{mode}:{role}:{fault}" not in only.split(","):
            self.skipTest("not selected by NCS_FAULT_ONLY")
        scen, sets, _ = MODES[mode]
        out = self.scratch.sub(f"{mode}-{role}-{fault}")
        p = t.start_launcher(t.scenario(scen), out, sets)
        procs_seen, pid = set(), None
        try:
            deadline = time.time() + 60
            while time.time() < deadline and pid is None:
                if p.poll() is not None:
                    self.fail(f"the launcher ended before the fault:\n{t.finish_launcher(p).describe()}")
                pid = target_pid(out, role)
                time.sleep(0.05)
            self.assertIsNotNone(pid, f"no {role} process appeared")
            # The loop runs once progress.json shows it (the recorder writes it); then a random moment.
            while time.time() < deadline and not os.path.exists(os.path.join(out, "progress.json")):
                if p.poll() is not None:
                    self.fail(f"the launcher ended before the loop ran:\n{t.finish_launcher(p).describe()}")
                time.sleep(0.05)
            # With the bridge, the loop runs once the base has been commanded to move (on a loaded
            # machine the first non-zero speed can come later than progress.json).
            cmd_log = os.path.join(out, "qbot_kobuki_commands.csv")
            while mode.startswith("bridge") and time.time() < deadline and \
                    not any(s != 0 for _, s in commands(cmd_log)):
                if p.poll() is not None:
                    self.fail(f"the launcher ended before the base moved:\n{t.finish_launcher(p).describe()}")
                time.sleep(0.05)
            at = 0.3 + self.rng.random() * 1.2
            t_end = time.time() + at
            while time.time() < t_end:
                procs_seen |= {q for q, _ in t.run_processes(out)}
                p.ncs_shm |= t.shm_mapped_by(t.run_processes(out))
                time.sleep(0.02)
            self.assertIsNone(p.poll(), "the run ended before the fault")
            procs_seen |= {q for q, _ in t.run_processes(out)}
            fault_mono = time.monotonic_ns()
            t_fault = time.time()
            os.kill(pid, FAULTS[fault])
            r = t.finish_launcher(p, timeout=60)
            took = time.time() - t_fault
        finally:
            if p.poll() is None:
                p.kill()
            try:
                os.kill(pid, signal.SIGCONT) if pid else None
            except OSError:
                pass
        bound = STEP_TIMEOUT + 1.0 if mode.startswith("lockstep") else 3.0
        base = ""
        if mode.startswith("bridge"):
            base = self.check_base(out, fault_mono, role, fault, took)
        RESULTS.append((mode, role, fault, f"{at:.2f}", f"{took:.2f}", f"{bound:.0f}", r.returncode, base or "-"))
        self.assertNotEqual(r.returncode, 0, r.describe())
        self.assertNotIn("Traceback", r.stderr)
        name = role if role != "bridge" else "bridge/"
        self.assertIn(name, r.stderr, f"the launcher does not name the {role}:\n{r.describe()}")
        self.assertTrue(any(w in r.stderr for w in FAULT_WORDS[fault]),
                        f"the launcher does not name the fault {fault}:\n{r.describe()}")
        self.assertLessEqual(took, bound, f"the launcher took {took:.2f} s (bound {bound} s):\n{r.describe()}")
        self.assertEqual(t.wait_gone(sorted(procs_seen), 5.0), [], "processes of the run still alive")
        self.assertEqual(t.run_processes(out), [])
        left = sorted(f for f in r.owned_shm if os.path.exists(os.path.join("/dev/shm", f)))
        self.assertEqual(left, [], "shared-memory files of the run left in /dev/shm")

    def check_base(self, out, fault_ns, role, fault, took):
        cmds = commands(os.path.join(out, "qbot_kobuki_commands.csv"))
        self.assertTrue(cmds, "the simulated base logged no command")
        self.assertTrue(any(s != 0 for ts, s in cmds if ts < fault_ns), "the base never moved before the fault")
        after = [(ts, s) for ts, s in cmds if ts >= fault_ns]
        zeros = [ts for ts, s in after if s == 0]
        self.assertTrue(zeros, "no zero-speed command after the fault")
        first_zero = (zeros[0] - fault_ns) * 1e-9
        # The recorder is not on the control path: the loop runs on until the launcher has
        # detected its loss (at once for a death, HANG_AFTER for a stop).
        allowed = 0.3 if role != "recorder" else took + 0.3
        self.assertLessEqual(first_zero, allowed, f"first zero command {first_zero:.3f} s after the fault")
        moving = [(ts - fault_ns) * 1e-9 for ts, s in after if s != 0 and ts > zeros[0]]
        self.assertEqual(moving, [], "non-zero commands after the first zero")
        self.assertEqual(after[-1][1], 0, "the last command is not zero")
        held = (zeros[-1] - zeros[0]) * 1e-9
        if role == "bridge":
            self.assertGreaterEqual(held, 1.0, f"zero speed was commanded for only {held:.2f} s after the bridge died")
        return f"zero after {first_zero * 1e3:.0f} ms, held {held:.1f} s"


def _add(mode, role, fault):
    setattr(FaultMatrix, f"test_{mode.replace('+', '_')}_{role}_{fault}", lambda self: self.run_case(mode, role, fault))


for _mode, (_s, _o, _roles) in MODES.items():
    for _role in _roles:
        for _fault in FAULTS:
            _add(_mode, _role, _fault)


if __name__ == "__main__":
    unittest.main(verbosity=2)
