"""Fast DDS shared-memory files: which ones live processes use, and removal of a run's own files
and of the leftovers of dead processes."""
import os
import shutil
import subprocess
import time

from .domains import DG, port_base


def shm_files_of(pids):
    """/dev/shm files the given processes map or hold open."""
    names = set()
    for pid in pids:
        try:
            with open(f"/proc/{pid}/maps") as f:
                for line in f:
                    i = line.find("/dev/shm/")
                    if i >= 0:
                        names.add(line[i + 9:].strip().replace(" (deleted)", ""))
            for fd in os.listdir(f"/proc/{pid}/fd"):
                try:
                    target = os.readlink(f"/proc/{pid}/fd/{fd}")
                except OSError:
                    continue
                if target.startswith("/dev/shm/"):
                    names.add(target[9:].replace(" (deleted)", ""))
        except OSError:
            pass
    return names


def used_shm_files():
    """Names of /dev/shm files some live process has mapped or open (Fast DDS lock files
    `<segment>_el` and port files are held open, not mapped)."""
    return shm_files_of(p for p in os.listdir("/proc") if p.isdigit())


def _remove(names):
    """Removes these /dev/shm files (those already gone are skipped); returns how many."""
    removed = 0
    for name in names:
        try:
            os.remove(os.path.join("/dev/shm", name))
            removed += 1
        except OSError:
            pass
    return removed


def remove_run_shm(owned):
    """Removes the /dev/shm files the run's own processes used (segments of a killed process
    stay behind, however young) once no live process uses them."""
    if not owned:
        return 0
    used = used_shm_files()
    return _remove(name for f in sorted(owned) for name in (f, f + "_el", "sem." + f) if name not in used)


def clean_shm(min_age=2.0, tool=True):
    """Removes Fast DDS shared-memory files that no live process maps any more (segments of
    killed processes stay in /dev/shm), then lets `fastdds shm clean` release zombie ports."""
    exe = shutil.which("fastdds") if tool else None
    if exe:  # ~0.9 s (a Python script): `ncs clean-shm` runs it, the end of a run does not
        subprocess.run([exe, "shm", "clean"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        files = [f for f in os.listdir("/dev/shm") if f.startswith(("fast_datasharing", "fastrtps_", "sem.fastrtps_"))]
    except OSError:
        return 0
    if not files:
        return 0
    used, now, removed = used_shm_files(), time.time(), 0
    for f in files:
        p = os.path.join("/dev/shm", f)
        base = f[:-3] if f.endswith("_el") else f
        try:
            if f in used or base in used or ("sem." + base) in used or now - os.stat(p).st_mtime < min_age:
                continue
            if f.endswith("_el") or (f.startswith("fastrtps_port") and (f + "_el") in files):
                continue  # port and segment lock files: fastdds shm clean decides, it tests their locks
            if f.startswith("sem.fastrtps_port") and f.endswith("_mutex") and f[4:-6] in files:
                # A port's mutex is open only while a process opens the port: unmapped most of the
                # time, yet removing it under a port in use lets two processes each create their
                # own and open the port at once. fastdds shm clean removes it with a zombie port.
                continue
            # A port whose lock file is gone and that no process maps was left by a killed process.
            os.remove(p)
            removed += 1
        except OSError:
            pass
    return removed


def clean_domain_ports(domain):
    """Removes the Fast DDS shared-memory port files of a finished run's domain that no live
    process holds. When every process of a run stops at once (Ctrl-C in a terminal signals the
    whole group) each one leaves the port to the others and the files stay; their `_el` locks
    are gone with the processes, so `fastdds shm clean` no longer sees them. The domain is this
    run's (DomainLock), so no other run can be using these ports."""
    base = port_base(domain)
    try:
        files = os.listdir("/dev/shm")
    except OSError:
        return 0
    used = used_shm_files()

    def of_domain(f):
        name = f[4:] if f.startswith("sem.") else f
        if not name.startswith("fastrtps_port") or f in used:
            return False
        digits = name[len("fastrtps_port"):].split("_")[0]
        return digits.isdigit() and base <= int(digits) < base + DG

    return _remove(f for f in files if of_domain(f))


def restore_tty_workers():
    """Puts back the kernel workers an ncs-bridge-guard raised (bridge/guard_main.cpp, TtyWorkers)
    and could not put back itself (it was killed): its file /tmp/ncs-tty-workers-PID lists them
    ("NICE" on the first line, the raised value; then "PID NICE-BEFORE"). Files of live guards are
    left alone. Returns how many workers were put back."""
    import glob
    restored = 0
    for path in glob.glob("/tmp/ncs-tty-workers-[0-9]*"):
        if path.endswith(".tmp"):
            continue
        guard = int(path.rsplit("-", 1)[1])
        try:
            with open(f"/proc/{guard}/comm") as f:
                if f.read().strip() == "ncs-bridge-guar":  # alive (comm is cut at 15 characters)
                    continue
        except OSError:
            pass
        try:
            with open(path) as f:
                lines = f.read().split("\n")
            raised = int(lines[0])
            for line in lines[1:]:
                if not line.strip():
                    continue
                pid, before = (int(x) for x in line.split())
                try:
                    with open(f"/proc/{pid}/comm") as f:
                        if not f.read().startswith("kworker/u"):
                            continue
                    if os.getpriority(os.PRIO_PROCESS, pid) == raised:  # not changed since by anyone else
                        os.setpriority(os.PRIO_PROCESS, pid, before)
                        restored += 1
                except OSError:
                    pass
            os.remove(path)
        except (OSError, ValueError):
            pass
    return restored
