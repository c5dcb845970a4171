"""Where a run's wall-clock time goes: start-up (from the start of the `ncs` process to the loops'
first step: packages and build checked, the scenario resolved, the processes started and matched;
a build that ran is left out), the loop (first step to last), shut-down (last step to every
process of the run ended and the summary read) and the figures. Written to <out>/wall.json and
printed after the summary table.

The steps' times are the plant's own stamps (send_ns of the first and the last row of each loop's
state.csv, CLOCK_MONOTONIC like time.monotonic_ns here), not the launcher's view of them."""
import json
import os
import time

_first_run = [True]


def process_start_ns():
    """CLOCK_MONOTONIC time at which this process started (/proc/self/stat counts it in clock ticks
    of CLOCK_BOOTTIME; the two clocks differ by the time suspended, read now)."""
    try:
        with open("/proc/self/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        start_ticks = int(fields[19])  # field 22, starttime (the fields after the name start at 3)
        ticks = os.sysconf("SC_CLK_TCK")
        boot_now, mono_now = time.clock_gettime_ns(time.CLOCK_BOOTTIME), time.monotonic_ns()
        return mono_now - (boot_now - start_ticks * 1_000_000_000 // ticks)
    except (OSError, ValueError, IndexError):
        return time.monotonic_ns()


def run_began_ns():
    """Where a run's start-up begins: the start of this process for its first run, now for any later
    one (a process that runs several, e.g. a sweep point by point). A build that this process ran
    before the run (a stale tree) is not start-up: its time is left out (the command's last line
    names it)."""
    if _first_run[0]:
        _first_run[0] = False
        from .bootstrap import build_seconds
        return process_start_ns() + int(build_seconds[0] * 1e9)
    return time.monotonic_ns()


def _ends(path):
    """(send_ns of the k = 0 row, largest send_ns among the last rows, rows) of a state.csv, or None."""
    try:
        with open(path, "rb") as f:
            header = f.readline().decode().strip().split(",")
            first = f.readline().decode().strip().split(",")
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - 8192))
            tail = f.read().decode(errors="replace").splitlines()[1:]
        i, ki = header.index("send_ns"), header.index("k")
        last = [int(r.split(",")[i]) for r in tail if r.count(",") == len(header) - 1]
        if first[ki] != "0" or not last:
            return None
        return int(first[i]), max(last), int(tail[-1].split(",")[ki]) + 1
    except (OSError, ValueError, IndexError):
        return None


def measure(out, loops, began_ns, ended_ns):
    """The breakdown of a run that recorded its states (CSV), else None."""
    ends = [e for e in (_ends(os.path.join(out, name, "state.csv")) for name in loops) if e]
    if not ends or len(ends) != len(loops):
        return None
    first, last = min(e[0] for e in ends), max(e[1] for e in ends)
    return {"startup_s": (first - began_ns) * 1e-9, "loop_s": (last - first) * 1e-9,
            "shutdown_s": (ended_ns - last) * 1e-9, "steps": min(e[2] for e in ends)}


def write(out, wall):
    tmp = os.path.join(out, "wall.json.tmp")
    with open(tmp, "w") as f:
        json.dump(wall, f, indent=1)
    os.replace(tmp, os.path.join(out, "wall.json"))


def text(wall):
    s = (f"wall time: start-up {wall['startup_s']:.2f} s (to the first step), loop {wall['loop_s']:.2f} s "
         f"({wall['steps']} steps), shut-down {wall['shutdown_s']:.2f} s (last step to every process ended)")
    if "figures_s" in wall:
        s += f", figures {wall['figures_s']:.2f} s"
    return s
