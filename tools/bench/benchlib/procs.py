"""/proc sampling of a benchmark's processes: peak RSS, CPU, roles, the recorder's health."""
import os
import signal
import threading


CLK_TCK = os.sysconf("SC_CLK_TCK")


def boot_uptime():
    with open("/proc/uptime") as f:
        return float(f.read().split()[0])


def proc_info(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            s = f.read()
        rest = s[s.rindex(")") + 2:].split()
        ppid = int(rest[1])
        cpu = (int(rest[11]) + int(rest[12])) / CLK_TCK
        start = int(rest[19]) / CLK_TCK
        hwm = rss = anon = shmem = None
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    hwm = int(line.split()[1])
                elif line.startswith("VmRSS:"):
                    rss = int(line.split()[1])
                elif line.startswith("RssAnon:"):
                    anon = int(line.split()[1])
                elif line.startswith("RssShmem:"):
                    shmem = int(line.split()[1])
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            cmd = [a.decode(errors="replace") for a in f.read().split(b"\0") if a]
        return ppid, cpu, start, hwm, rss, cmd, anon, shmem
    except (OSError, ValueError, IndexError):
        return None


def role_of(cmd):
    exe = os.path.basename(cmd[0]) if cmd else "?"
    role = exe[4:] if exe.startswith("ncs-") else exe
    loop = "*"
    for i, a in enumerate(cmd):
        if a == "--role" and i + 1 < len(cmd):
            role = cmd[i + 1]
        if a == "--loop" and i + 1 < len(cmd):
            loop = cmd[i + 1] if loop == "*" else loop + "+"
    if role == "record":
        role = "recorder"
    return role, loop


class ProcSampler:
    """Samples every ncs-* child of this process (the launcher's processes) from /proc."""

    def __init__(self, interval=0.25, nudge_after=5.0):
        self.interval, self.seen, self.stop_flag = interval, {}, threading.Event()
        self.me = os.getpid()
        self.thread = threading.Thread(target=self.loop, daemon=True)
        self.nudge_after, self.idle_since, self.nudged = nudge_after, None, None

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *a):
        self.stop_flag.set()
        self.thread.join()

    def sample(self):
        now = boot_uptime()
        for d in os.listdir("/proc"):
            if not d.isdigit():
                continue
            info = proc_info(int(d))
            if not info or info[0] != self.me:
                continue
            ppid, cpu, start, hwm, rss, cmd, anon, shmem = info
            if not cmd or not os.path.basename(cmd[0]).startswith("ncs-") or os.path.basename(cmd[0]) == "ncs-check":
                continue
            e = self.seen.setdefault(int(d), {"cmd": cmd, "start": start, "cpu": 0.0, "hwm_kb": 0, "rss_kb": 0, "anon_kb": 0,
                                              "shmem_kb": 0, "last": now})
            e["anon_kb"] = max(e["anon_kb"], anon or 0)
            e["shmem_kb"] = max(e["shmem_kb"], shmem or 0)
            e["cpu"], e["last"] = cpu, now
            e["hwm_kb"] = max(e["hwm_kb"], hwm or 0)
            e["rss_kb"] = max(e["rss_kb"], rss or 0)
            e["alive_at"] = now
        self.check_recorder(now)

    def check_recorder(self, now):
        """The recorder ends 5 s after the plant's DONE heartbeat at the latest; when that heartbeat
        is lost (docs/BENCHMARKS.md) it waits for the launcher's SIGTERM after 30 s. Once every
        plant and middle process has exited, give it the same 5 s, then SIGUSR2 it ("the run is
        over": it writes everything and exits 0; SIGTERM before its loops ended is a failure)."""
        if self.nudged or not self.nudge_after:
            return
        alive = {pid: e for pid, e in self.seen.items() if e.get("alive_at") == now}
        roles = {pid: role_of(e["cmd"])[0] for pid, e in self.seen.items()}
        plants = [pid for pid, r in roles.items() if r in ("plant", "bridge")]
        rec = [pid for pid in alive if roles[pid] == "recorder"]
        others = [pid for pid in alive if roles[pid] != "recorder"]
        if not plants or others or not rec:
            self.idle_since = None
            return
        self.idle_since = self.idle_since or now
        if now - self.idle_since >= self.nudge_after:
            try:
                os.kill(rec[0], signal.SIGUSR2)
                self.nudged = {"pid": rec[0], "after_s": now - self.idle_since}
            except OSError:
                pass

    def loop(self):
        while not self.stop_flag.is_set():
            self.sample()
            self.stop_flag.wait(self.interval)

    def domains(self):
        out = set()
        for e in self.seen.values():
            c = e["cmd"]
            for i, a in enumerate(c[:-1]):
                if a == "--domain" and c[i + 1].isdigit():
                    out.add(int(c[i + 1]))
        return out

    def report(self):
        out = []
        for pid, e in sorted(self.seen.items()):
            role, loop = role_of(e["cmd"])
            life = max(1e-6, e["last"] - e["start"])
            out.append({"pid": pid, "role": role, "loop": loop, "peak_rss_mb": e["hwm_kb"] / 1024.0,
                        "peak_private_mb": e["anon_kb"] / 1024.0, "peak_shared_memory_mb": e["shmem_kb"] / 1024.0,
                        "cpu_s": e["cpu"], "cpu_pct": 100.0 * e["cpu"] / life, "seconds": life})
        return out


def resource_summary(procs):
    if not procs:
        return {"processes": 0}
    worst = max(procs, key=lambda p: p["peak_rss_mb"])
    by_role = {}
    for p in procs:
        r = by_role.setdefault(p["role"], {"processes": 0, "peak_rss_mb": 0.0, "cpu_pct_mean": 0.0})
        r["processes"] += 1
        r["peak_rss_mb"] = max(r["peak_rss_mb"], p["peak_rss_mb"])
        r["cpu_pct_mean"] += p["cpu_pct"]
    for r in by_role.values():
        r["cpu_pct_mean"] /= r["processes"]
    return {"processes": len(procs), "max_peak_rss_mb": worst["peak_rss_mb"], "max_rss_role": worst["role"],
            "max_peak_private_mb": max(p.get("peak_private_mb", 0.0) for p in procs),
            "max_peak_shared_memory_mb": max(p.get("peak_shared_memory_mb", 0.0) for p in procs),
            "total_cpu_pct": sum(p["cpu_pct"] for p in procs), "by_role": by_role}
