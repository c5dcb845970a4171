"""What a benchmark leaves behind: its shared-memory files, its processes."""
import os
import time

from ncslib.domains import domain_of_port

from .procs import boot_uptime, proc_info


def port_domain(name):
    """Domain of a Fast DDS shared-memory port file (fastrtps_port<N>[_el], sem.fastrtps_port<N>_mutex), else None."""
    import re
    m = re.match(r"^(?:sem\.)?fastrtps_port(\d+)", name)
    if not m:
        return None
    return domain_of_port(int(m.group(1)))


def cleanup_shm(b, before):
    """tools/ncs clean-shm (segments no live process maps), then the port files Fast DDS leaves
    behind for the domains this benchmark used, when no live process maps them."""
    b.ncs.clean_shm(0.0)
    try:
        now = set(os.listdir("/dev/shm"))
    except OSError:
        return
    used = b.ncs.used_shm_files()
    for name in sorted(now - before):
        d = port_domain(name)
        if d is None or d not in b.domains or name in used:
            continue
        try:
            os.remove(os.path.join("/dev/shm", name))
        except OSError:
            pass


def leftover_processes(bindir, since):
    """Processes of this benchmark still alive: our children, or binaries of our build started after `since`."""
    boot = time.time() - boot_uptime()
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == os.getpid():
            continue
        info = proc_info(int(d))
        if not info or not info[5]:
            continue
        ppid, _, start, _, _, cmd = info[:6]
        ours = cmd[0].startswith(bindir + "/") and boot + start >= since - 1
        if ppid == os.getpid() or ours:
            out.append({"pid": int(d), "cmd": " ".join(cmd)[:200]})
    return out
