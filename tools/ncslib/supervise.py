"""A run of a scenario (run_scenario): its plan, the processes it starts, their supervision
(failures, hangs, the end of the plant), their stop and the run's summary. The process mechanics
(Proc, AlivePipe, terminate) are in procs.py."""
import glob
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time

from .domains import DomainLock
from .keys import require_keystore
from .paths import binary, log, test_break
from .plan import plan
from .live import LiveError
from .procs import (AlivePipe, Proc, exit_text, kernel_stacks, process_state, stack_summary, terminate, thread_report,
                    user_stacks)
from . import figures, wall
from .report import print_summary, show_progress, summarize, warn_incomplete_records
from .shm import clean_domain_ports, clean_shm, remove_run_shm, restore_tty_workers, shm_files_of


class Interrupted(Exception):
    pass


def print_external_contract(loops, domain, startup_timeout):
    """Prints what each external unit (loops.<loop>.<role>.external: true) must publish and
    subscribe; returns [(loop, role, endpoints)]."""
    externals = [(l["name"], e["role"], e["endpoints"]) for l in loops for e in l.get("external", [])]
    for loop, role, eps in externals:
        log(f"external unit: {role} of loop {loop} (not started; start yours now: DDS domain {domain}, "
            f"matched within clock.startup_timeout = {startup_timeout:g} s). docs/EXTERNAL.md:")
        for e in eps:
            opt = " (required)" if e["required"] else " (optional)"
            sys.stderr.write(f"    {e['direction']:<9} {e['topic']}  type {e['type']}{opt}\n"
                             f"              QoS: {e['qos']}\n")
    return externals


def external_missing(externals, startup_timeout):
    parts = []
    for loop, role, eps in externals:
        req = [f"{e['direction']} {e['topic']}" for e in eps if e["required"]]
        parts.append(f"{role} of loop {loop} ({', '.join(req)})")
    return (f"external unit never appeared within clock.startup_timeout = {startup_timeout:g} s: "
            + "; ".join(parts) + "; the loop did not start")


def start_live(live):
    """The live view (ncs run --live: tools/ncslib/live.py) before any process starts, or None."""
    if live is None:
        return None
    try:
        return live()
    except LiveError as e:
        log(str(e))
        raise SystemExit(2)


def realtime_note(info):
    """One line when the real-time setup the scenario asks for is not permitted here (the run goes on)."""
    rt = info.get("realtime", {})
    refused = []
    if int(rt.get("priority", 0)) > 0 and not rt.get("fifo_permitted", True):
        refused.append(f"SCHED_FIFO {rt['priority']} (clock.realtime_priority)")
    if rt.get("lock_memory") and not rt.get("lock_permitted", True):
        refused.append("memory locking (clock.lock_memory)")
    if not refused:
        return None
    return ("real-time setup not permitted: " + " and ".join(refused) + " need root, CAP_SYS_NICE/an rtprio limit "
            "or an unlimited memlock limit; going on unprivileged (timing: see summary.json)")


def _failed(procs, sims, alive):
    """Processes of the run that failed: a guard that reported its bridge's failure first (it is
    still holding the base at zero), then every one that exited non-zero."""
    failed = [p for p in procs if p.poll() is None and p.p.pid in alive.child_failed]
    return failed + [p for p in procs + sims if p.poll() not in (None, 0)]


PEER_FAILED = re.compile(r"\] (\w+) of loop (\S+) failed: (stopped by SIG\w+|killed by SIG\w+)")


def _peer_named(p, procs):
    """(process, how) of the unit that p's log says failed by a signal ('controller of loop qbot
    failed: stopped by SIGTERM ...'): p then failed because of it."""
    for m in reversed(list(PEER_FAILED.finditer(p.tail(20)))):
        for q in procs:
            if q is not p and q.name in (f"{m.group(1)}/{m.group(2)}", m.group(1)):
                return q, m.group(3) + f" (as {p.name} reports)"
    return None


def _own_code(p, alive):
    """The exit code of p, or of the bridge its guard reported."""
    return alive.child_failed[p.p.pid] if p.poll() is None else p.poll()


def _by_signal(code):
    """An exit by a signal (or a hang the guard killed): a cause, not a consequence."""
    return code is not None and (code < 0 or code == 124 or 128 < code < 160)


# A secured run whose processes did not all match within clock.startup_timeout is started again
# from nothing, at most this many times in all: Fast DDS 2.9.1 leaves a pair of participants
# half-authenticated now and then, and the units' own rejoins (common/dds_process.cpp) mend most
# such starts, not every one (docs/SECURITY.md, "Start-up").
START_ATTEMPTS = 3


def run_scenario(scenario, sets, out, quiet=False, timeout=None, plot=True, label=None, live=None):
    """One run: returns (exit code, summary dict or None). live: a factory of the live view.
    A secured start that did not match is made again (START_ATTEMPTS); the failed start's logs are
    kept in out/start-attempt-N/, and summary.json says "start_attempts". A folder run in before keeps
    no start-attempt-N/ of an earlier run (it would pass for this run's)."""
    for old in glob.glob(os.path.join(out, "start-attempt-*")):
        shutil.rmtree(old, ignore_errors=True)
    for attempt in range(1, START_ATTEMPTS + 1):
        # The live view serves one run; NCS_TEST_BREAK_NO_RESTART: the negative control of the restart.
        may_restart = attempt < START_ATTEMPTS and live is None and not test_break("NO_RESTART")
        code, summary, unmatched = _run_once(scenario, sets, out, quiet, timeout, plot, label, live, may_restart)
        if not unmatched:
            if attempt > 1:
                _note_start_attempts(out, summary, attempt)
            return code, summary
        keep = os.path.join(out, f"start-attempt-{attempt}")
        shutil.rmtree(keep, ignore_errors=True)
        os.makedirs(keep)
        for name in ("logs", "summary.json"):
            if os.path.exists(os.path.join(out, name)):
                os.rename(os.path.join(out, name), os.path.join(keep, name))
        log(f"secured start: not every process matched within clock.startup_timeout (Fast DDS 2.9.1 left a "
            f"handshake half done); starting the run again, attempt {attempt + 1} of {START_ATTEMPTS} (the failed "
            f"start's logs: {keep})")
    raise AssertionError("unreachable: the last attempt never restarts")


def _note_start_attempts(out, summary, attempts):
    """summary.json of a run that started at its attempt `attempts` says so."""
    spath = os.path.join(out, "summary.json")
    if summary is None or not os.path.exists(spath):
        return
    summary["start_attempts"] = attempts
    with open(spath + ".tmp", "w") as f:
        json.dump(summary, f, indent=2)
    os.replace(spath + ".tmp", spath)


def _run_once(scenario, sets, out, quiet, timeout, plot, label, live, may_restart):
    """One attempt of run_scenario: (exit code, summary or None, whether it was a secured start that
    did not match and is to be made again; nothing after the stop is done then)."""
    run = _Run(scenario, sets, out, quiet, label, live, may_restart)
    old_int = signal.signal(signal.SIGINT, _on_sigint)
    old_term = signal.signal(signal.SIGTERM, _on_sigint)
    try:
        run.start_processes()
        run.supervise(timeout)
        run.stop()
    except Interrupted:
        log("interrupted: stopping every process of the run")
        terminate(run.procs + run.sims)
        run.code = 130
        run.why.append("interrupted (SIGINT/SIGTERM to the launcher)")
    finally:
        signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGTERM, old_term)
        run.clean_up()
    if not quiet:
        sys.stderr.write("\n")
    if run.unmatched_start:
        return run.code, None, True
    summary = run.summarise()
    run.finish(summary, plot)
    return run.code, summary, False


def _on_sigint(signum, frame):
    raise Interrupted()


class _Run:
    """The state of one attempt of a run, and its steps: plan (the constructor), start_processes,
    supervise, stop, clean_up, summarise, finish."""

    def __init__(self, scenario, sets, out, quiet, label, live, may_restart):
        self.began_ns = wall.run_began_ns()
        self.out, self.quiet, self.may_restart = out, quiet, may_restart
        os.makedirs(out, exist_ok=True)
        resolved = os.path.join(out, "scenario.resolved.yaml")
        self.info = plan(scenario, sets, resolved)  # validation: nothing starts on a bad scenario
        require_keystore(self.info)                 # secured run: every identity loads, or nothing starts
        self.live = start_live(live)                # its port taken, or nothing starts
        self.lock = DomainLock(self.info["domain"])
        self.domain = self.lock.domain
        self.logdir = os.path.join(out, "logs")
        os.makedirs(self.logdir, exist_ok=True)
        for stale in ("summary.json", "progress.json", "summary.json.tmp", "progress.json.tmp", "wall.json"):
            if os.path.exists(os.path.join(out, stale)):
                os.remove(os.path.join(out, stale))
        # --out for every process: in lockstep the units write the signal files themselves
        # (recording.collect: local); the recorder writes the metadata and the summary.
        self.common = ["--scenario", resolved, "--domain", str(self.domain), "--out", out]
        self.procs, self.sims, self.owned_shm = [], [], set()
        self.alive = AlivePipe()
        self.code, self.why = 0, []  # why the run failed (the launcher's own words), for summary.json
        self.unmatched_start, self.externals = False, []
        self._stopped, self._failed_procs = None, []  # of the latest check (_a_process_failed)
        self.loop_names = [l["name"] for l in self.info["loops"]]
        log(f"{label or self.info['name']}: {len(self.info['loops'])} loop(s), {self.info['mode']}, "
            f"T = {self.info['period']} s, {self.info['duration']} s, domain {self.domain}, output {out}")
        note = realtime_note(self.info)
        if note:
            log(note)

    # ------------------------------------------------------------------ start
    def start_processes(self):
        """Every process of the plan (ncs-check's `processes`, in its order: simulated bases and the
        discovery server, the recorder, the middle units, the shared media, the plants and bridges),
        started as it says, with only what the run knows filled in (expand)."""
        for entry in self.info["processes"]:
            if entry.get("replaced_by_env") and os.environ.get(entry["replaced_by_env"]):
                continue  # the user's own (the discovery server)
            cmd = self.expand(entry)
            if entry.get("fifo", 0) > 0 and shutil.which("chrt"):
                cmd = ["chrt", "-f", str(entry["fifo"])] + cmd
            proc = Proc(entry["name"], cmd, self.logdir, entry["kind"], self.alive if entry["kind"] != "sim" else None)
            (self.sims if entry["kind"] == "sim" else self.procs).append(proc)
            self._settle(entry)
        self.externals = print_external_contract(self.info["loops"], self.domain, self.info["startup_timeout"])

    def expand(self, entry):
        """A plan entry's command: @bin:NAME the build's program, @program:NAME one on PATH (else the
        entry's fallback_argv), @common the run's --scenario/--domain/--out, {domain} and {out}."""
        argv = entry["argv"]
        if any(a.startswith("@program:") and not shutil.which(a[9:]) for a in argv) and entry.get("fallback_argv"):
            argv = entry["fallback_argv"]
        cmd = []
        for a in argv:
            if a == "@common":
                cmd += self.common
            elif a.startswith("@bin:"):
                cmd.append(binary(a[5:]))
            elif a.startswith("@program:"):
                cmd.append(shutil.which(a[9:]) or a[9:])
            else:
                cmd.append(self._fill(a))
        return cmd

    def _fill(self, text):
        """{domain} and {out} of a plan entry's text: this run's."""
        return text.replace("{domain}", str(self.domain)).replace("{out}", self.out)

    def _settle(self, entry):
        """What the plan says to wait for once the process started: a path it creates (a simulated
        base's pseudo-terminal link, 2 s at most), or a time (a server with nothing to wait on)."""
        path = entry.get("wait_for_path")
        if path:
            path = self._fill(path)
            for _ in range(100):
                if os.path.exists(path):
                    break
                time.sleep(0.02)
        if entry.get("settle_s"):
            time.sleep(float(entry["settle_s"]))

    # ------------------------------------------------------------------ supervise
    def supervise(self, timeout):
        """Until the plants are done or the run fails: a failed process, a hang, a process that
        never reported alive, a middle unit that quit early, the run's time limit."""
        info = self.info
        t_start = time.monotonic()
        limit = timeout or max(120.0, 30.0 * info["duration"] + 60.0)
        # A process of the run that stops answering (SIGSTOP, a deadlock) is named and the run
        # stopped: no alive record for HANG_AFTER s, or none at all within the startup time.
        # 1 s for a loop; a process serving many loops (or many processes on 2 cores) gets more.
        hang_after = float(os.environ.get("NCS_HANG_AFTER", 1.0 + 0.05 * max(0, len(info["loops"]) - 1)))
        # Loading a scenario of many loops and building their endpoints takes a while on 2 cores.
        first_alive_within = float(info.get("startup_timeout", 20.0)) + 15.0 + 1.0 * len(info["loops"])
        last_shown, last_shm = 0.0, 0.0
        while True:
            self.alive.read()
            if self.live:
                self.live.update(self.procs, self.alive, self.loop_names)
            if time.monotonic() - last_shm > (0.2 if len(self.procs) <= 16 else 1.0):  # the run's own shm files
                last_shm = time.monotonic()
                self.owned_shm |= shm_files_of([p.p.pid for p in self.procs if p.poll() is None]
                                               + list(self.alive.owner))
            if self._a_process_failed() or self._a_process_hung(hang_after) or self._silent(first_alive_within):
                break
            if self._quit_early() or all(p.poll() == 0 for p in self.procs if p.kind == "plant"):
                break
            if time.monotonic() - t_start > limit:
                self._fail(f"run did not finish within {limit:.0f} s; stopping it",
                           f"run did not finish within {limit:.0f} s")
                break
            if not self.quiet and time.monotonic() - last_shown > 1.0:
                last_shown = time.monotonic()
                show_progress(self.out, info["duration"])
            # Every 0.1 s, and within a few milliseconds of a plant's end: a plant that said it is
            # ending ('E') is looked at every 5 ms until it has exited (the run's end is not
            # delayed by this loop's period).
            plants = [p.p.pid for p in self.procs if p.kind == "plant"]
            if any(pid in self.alive.ended for pid in plants):
                time.sleep(0.005)
            else:
                self.alive.wait(0.1, ending=plants)
        if self.live:
            self.live.update(self.procs, self.alive, self.loop_names)  # the cause of a failure, before the others stop

    def _fail(self, message, why):
        log(message)
        self.why.append(why)
        self.code = 1

    def _failed_first(self):
        """The failed processes, the cause first: a guard that reported its bridge's failure comes
        first (it is still holding the base at zero, while peers may fail because of the dead bridge
        meanwhile), a death by a signal before a peer's exit code 1; and whether one of the run is
        stopped (SIGSTOP), which is then the cause."""
        procs, alive = self.procs, self.alive
        failed = _failed(procs, self.sims, alive)
        # A stopped process (SIGSTOP) keeps the middleware's shared-memory locks: a peer waiting
        # on one gives up and aborts ("Interprocess mutex timeout", SIGABRT), or times out, before
        # the stopped one's silence counts as a hang. The stopped one is the cause then.
        stopped = alive.stopped(procs) if failed else None
        if failed and not stopped and not any(_by_signal(_own_code(q, alive)) for q in failed):
            # A peer fails (exit code 1) within milliseconds of the unit it lost, and may be seen
            # first: the unit's own death by a signal is what the run is stopped for. A short
            # settle finds it (the guard stops the base meanwhile, independently of this).
            settle = time.monotonic() + 0.3
            while time.monotonic() < settle and not any(_by_signal(_own_code(q, alive)) for q in failed):
                time.sleep(0.02)
                alive.read()
                failed += [q for q in _failed(procs, self.sims, alive) if q not in failed]
        failed.sort(key=lambda q: not _by_signal(_own_code(q, alive)))  # stable: a guard's report next
        return failed, stopped

    def _a_process_failed(self):
        """A failed process (and none stopped): named with how it ended and its log's last lines."""
        failed, stopped = self._failed_first()
        by_signal = failed and _by_signal(_own_code(failed[0], self.alive))
        named = _peer_named(failed[0], self.procs) if failed and not by_signal else None
        if named:  # still flushing its reports after the signal: the peer's log names it and why
            failed.insert(0, named[0])
        self._stopped, self._failed_procs = stopped, failed
        if not failed or stopped:
            return False
        p = failed[0]
        if named:
            how = named[1]
        elif p.poll() is None:  # a guard that reported its bridge's failure
            how = exit_text(self.alive.child_failed[p.p.pid])
        else:
            how = p.describe_exit()
        if test_break("BLAME"):  # negative control: blame another process of the run
            p = next(q for q in self.procs + self.sims if q is not p)
        unmatched = "did not match within clock.startup_timeout" in p.tail(20)
        secured = (self.info.get("security") or {}).get("enabled")
        self.unmatched_start = bool(self.may_restart and secured and not self.externals and unmatched)
        if self.externals and unmatched:
            # A peer of an external unit gave up waiting for it: name the unit and its topics.
            msg = external_missing(self.externals, self.info["startup_timeout"])
            self._fail(msg, msg)
        self._fail(f"{p.name} failed ({how}); stopping the run. Last lines of {p.log_path}:",
                   f"{p.name} failed ({how})" + "".join(
                       f": {l}" for l in p.tail(3).strip().splitlines() if l.strip() and not l.startswith("$ "))[:300])
        sys.stderr.write("  " + p.tail().replace("\n", "\n  ") + "\n")
        return True

    def _a_process_hung(self, hang_after):
        """A stopped or hung process: named, every thread of the run written down, killed."""
        h = self._stopped or self.alive.hung(self.procs, hang_after)
        if not h:
            return False
        p, pid, silent, state = h
        if test_break("LEAVE_HUNG"):  # negative control: forget the stopped process, leave it behind
            self.procs.remove(p)
            pid = None
        if test_break("BLAME"):  # negative control: blame another process of the run
            p = next(q for q in self.procs if q is not p)
        who = p.name if pid in (None, p.p.pid) else f"{p.name} (pid {pid} under pid {p.p.pid})"
        report = os.path.join(self.out, "logs", "hang-threads.txt")
        # A blocked process (sleeping, not stopped by a signal): where its threads wait (gdb,
        # a few seconds) is the only evidence of a deadlock; a run in CI leaves nothing else.
        # Where each thread waits in the kernel first (/proc: instant; gdb cannot stop a thread in
        # state D, and a CI run once left only "state D" behind).
        kernel = kernel_stacks(pid) if pid else []
        stacks = user_stacks(pid, timeout=8.0) if pid and str(state).startswith(("S", "D")) else ""
        try:
            with open(report, "w") as f:
                f.write(thread_report(self.procs + self.sims))
                if kernel:
                    f.write(f"\n{who}: every thread in the kernel (/proc)\n" + "\n".join(kernel) + "\n")
                if stacks:
                    f.write(f"\n{who}: every thread's call stack (gdb)\n{stacks}")
        except OSError:
            report = None
        self._fail(f"{who} stopped answering: no sign of life for {silent:.1f} s, process state {state}; "
                   f"killing it and stopping the run" + (f" (every thread of the run: {report})" if report else ""),
                   f"{who} stopped answering (process state {state})")
        blocked = str(state).startswith("D") or (str(state).startswith("S") and not stacks)
        for line in kernel[:16] if blocked else []:
            sys.stderr.write(f"ncs:   {who} thread {line}\n")  # the evidence, in the log of a run that is gone (CI)
        for line in stack_summary(stacks)[:16]:
            sys.stderr.write(f"ncs:   {who} thread {line}\n")
        if self._stopped:  # said after the cause, so that the first failure line stays the stopped one's
            first = self._failed_procs[0]
            how = first.describe_exit() if first.poll() is not None else "reported a failure"
            self._fail(f"(meanwhile {first.name}: {how}, waiting on the stopped process)",
                       f"meanwhile {first.name}: {how}")
        try:
            os.kill(pid, signal.SIGKILL) if pid else None
        except OSError:
            pass
        return True

    def _silent(self, first_alive_within):
        """A process that never reported alive within the start-up time (and is not busy starting)."""
        now = time.monotonic()
        silent = [p for p in self.procs if p.poll() is None and p.p.pid not in self.alive.last
                  and now - p.started > first_alive_within
                  and (not (process_state(p.p.pid) or "").startswith(("R", "D"))
                       or now - p.started > 3 * first_alive_within)]
        if silent:
            self._fail(f"{silent[0].name} never reported alive within {first_alive_within:.0f} s "
                       f"(process state {process_state(silent[0].p.pid)}); stopping the run",
                       f"{silent[0].name} never reported alive")
        return bool(silent)

    def _quit_early(self):
        quit_early = [p for p in self.procs if p.kind == "middle" and p.poll() == 0]
        if quit_early:
            self._fail(f"{quit_early[0].name} exited before the plant finished; stopping the run",
                       f"{quit_early[0].name} exited before the plant finished")
        return bool(quit_early)

    # ------------------------------------------------------------------ stop
    def stop(self):
        """A failed run: everything at once, guards (they stop the base) never cut short. Then the
        orderly end: the middle units' final reports, the plants, the recorder's files."""
        procs = self.procs
        if self.code != 0:
            guards = [p for p in procs if p.name.startswith("bridge/")]
            for g in guards:
                if g.poll() is None:
                    g.p.send_signal(signal.SIGUSR1)
            # Demoted first: a failed run's processes must get the CPU to end (procs.demote).
            terminate([p for p in procs if p not in guards], grace=1.0, sig=signal.SIGUSR1, demote_first=True)
            terminate(guards, sig=signal.SIGUSR1)
        # SIGUSR2 says "the run is over" (a unit that missed its plant's DONE heartbeat must not
        # take the stop for a failure); guards (bridge/...) have exited with their bridge by now.
        terminate([p for p in procs if p.kind == "middle"], sig=signal.SIGUSR2)
        terminate([p for p in procs if p.kind == "plant"])
        rec = [p for p in procs if p.kind == "recorder"]
        if rec and self.code == 0:
            try:
                rec[0].p.wait(30)
            except subprocess.TimeoutExpired:
                self._fail("recorder did not finish writing within 30 s", "recorder did not finish writing within 30 s")
            if rec[0].poll() not in (None, 0):
                self._fail(f"recorder failed ({rec[0].describe_exit()}):\n" + rec[0].tail(),
                           f"recorder failed ({rec[0].describe_exit()})" + "".join(
                               f": {l}" for l in rec[0].tail(2).strip().splitlines()
                               if l.strip() and not l.startswith("$ "))[:300])
        terminate(procs + self.sims)
        if self.live:
            self.live.update(procs, self.alive, self.loop_names, stopping=self.code != 0)

    def clean_up(self):
        """Logs and the alive pipe closed, the run's /dev/shm files and port files removed, the domain free."""
        for p in self.procs + self.sims:
            p.log.close()
        self.alive.close()
        if not test_break("KEEP_SHM"):  # negative control: leave the run's /dev/shm files behind
            remove_run_shm(self.owned_shm)
            clean_domain_ports(self.domain)  # before the domain is free for another run
        self.lock.release()
        if not test_break("KEEP_SHM"):
            clean_shm(tool=False)  # this run's own files went with remove_run_shm and clean_domain_ports
            restore_tty_workers()  # a guard that was killed could not put them back itself

    # ------------------------------------------------------------------ summary
    def summarise(self):
        """summary.json (a failed run's from the rows on disk, with the launcher's reason), printed
        and checked; the run fails when the summary says it did. Returns it, or None."""
        info, out = self.info, self.out
        spath = os.path.join(out, "summary.json")
        if info["recording"] and (self.code != 0 or not os.path.exists(spath)):
            # The recorder may be dead, or wrote its summary before the failure.
            if self.code == 0:
                self.why.append("the recorder wrote no summary.json")
            summarize(out, status="failed", reason="; ".join(self.why) or f"run failed (exit code {self.code})")
        if not os.path.exists(spath):
            if info["recording"]:
                log("no summary.json was written")
                self.code = self.code or 1
            return None
        with open(spath) as f:
            summary = json.load(f)
        if not self.quiet:
            print_summary(summary)
        warn_incomplete_records(summary, info)
        self._note_starved(spath, summary)
        timing = summary.get("timing", {})
        if timing.get("verdict") == "degraded":
            # Said even with --quiet: the emulator's own lateness must not pass for network delay.
            log(f"timing degraded: {timing.get('reason')} (the emulator's own lateness, not the scenario's network; "
                "docs/TOPICS.md, \"Timing\")")
        if self.code == 0 and summary.get("status", "ok") != "ok":
            log(f"run failed: {summary.get('reason')}")
            self.code = 1
        return summary

    def _note_starved(self, spath, summary):
        """summary.json's bridge_starved: per bridge, the silences of its serial thread that its guard
        found starved by the machine, not hung (docs/TOPICS.md, "The bridge under load"); said in a line."""
        try:
            self.alive.read()  # the last records, if the pipe is still open
        except OSError:
            pass
        starved = {}
        for p in self.procs:
            ms = self.alive.starved.get(p.p.pid)
            if ms:
                starved[p.name] = {"episodes": len(ms), "longest_ms": max(ms)}
                log(f"{p.name}: its serial thread was starved {len(ms)} time(s) (the longest {max(ms)} ms): the "
                    "machine's latency, not a hang (docs/TOPICS.md, \"The bridge under load\")")
        if not starved:
            return
        summary["bridge_starved"] = starved
        with open(spath + ".tmp", "w") as f:
            json.dump(summary, f, indent=2)
        os.replace(spath + ".tmp", spath)

    def finish(self, summary, plot):
        """The live view's end, the figures, wall.json."""
        if self.live:
            self.live.end(self.code, summary, self.why)
        ok = self.code == 0
        times = wall.measure(self.out, self.loop_names, self.began_ns, time.monotonic_ns()) if ok else None
        if ok and plot and summary:
            t_fig = time.monotonic()
            figures.run(self.out)
            if times:
                times["figures_s"] = time.monotonic() - t_fig
        if times:
            wall.write(self.out, times)
            if not self.quiet:
                log(wall.text(times))
