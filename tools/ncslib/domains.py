"""DDS domains: the Fast DDS port formula (the one place it is written), the well-known ports a
domain's participants bind, and the per-user lock that gives every run a domain of its own."""
import fcntl
import os
import random
import socket
import time

# RTPS well-known ports (Fast DDS defaults): port base PB, domain gain DG, participant gain PG,
# offsets d0 (metatraffic multicast), d1 (metatraffic unicast), d2 (user multicast), d3 (user unicast).
PB, DG, PG = 7400, 250, 2
D0, D1, D2, D3 = 0, 10, 1, 11


def port_base(d):
    """The first port of domain d: PB + DG d; the domain's ports are [port_base(d), port_base(d) + DG)."""
    return PB + DG * d


def domain_of_port(port):
    """The domain a port (or a Fast DDS shared-memory port file's number) belongs to."""
    return (port - PB) // DG


def metatraffic_unicast_port(d, participant_id):
    """PB + DG d + d1 + PG participant_id: the discovery port a participant of domain d binds."""
    return port_base(d) + D1 + PG * participant_id


def domain_in_use(d):
    """True if some participant already holds the well-known ports of domain d on this host."""
    for port in (metatraffic_unicast_port(d, i) for i in range(4)):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return True
        finally:
            s.close()
    return False


def lock_dir():
    """The user's own folder of domain locks: /tmp/ncs-domains-<uid>, created 0700, never a
    symlink, owned by this user (anything else is refused with a clear message)."""
    d = os.environ.get("NCS_LOCK_DIR") or f"/tmp/ncs-domains-{os.getuid()}"
    try:
        os.mkdir(d, 0o700)
    except FileExistsError:
        pass
    except OSError as e:
        raise SystemExit(f"ncs: cannot create the domain lock folder {d}: {e.strerror}")
    try:
        st = os.lstat(d)
    except OSError as e:
        raise SystemExit(f"ncs: domain lock folder {d}: {e.strerror}")
    import stat as st_mod
    if not st_mod.S_ISDIR(st.st_mode):
        raise SystemExit(f"ncs: domain lock folder {d} is not a folder (a symlink or a file?): remove it")
    if st.st_uid != os.getuid():
        raise SystemExit(f"ncs: domain lock folder {d} belongs to uid {st.st_uid}, not to you: remove it")
    if st.st_mode & 0o077:
        os.chmod(d, 0o700)
    return d


class DomainLock:
    """Holds <lock dir>/<d>.lock for the run so that parallel runs never share a domain."""

    def __init__(self, fixed=-1):
        folder = lock_dir()
        rng = random.Random(os.getpid() ^ int(time.time() * 1e6))
        candidates = [fixed] if fixed >= 0 else rng.sample(range(1, 200), 199)
        for d in candidates:
            path = os.path.join(folder, f"{d}.lock")
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
            except OSError as e:
                if fixed >= 0:
                    raise SystemExit(f"ncs: cannot open the domain lock {path}: {e.strerror} (remove the stray file)")
                continue  # a stray file (a symlink, another owner's): try the next domain
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                if fixed >= 0:
                    raise SystemExit(f"ncs: domain {fixed} is in use by another run on this host")
                continue
            if fixed < 0 and domain_in_use(d):
                os.close(fd)
                continue
            self.domain, self.fd = d, fd
            return
        raise SystemExit("ncs: no free DDS domain found")

    def release(self):
        os.close(self.fd)
