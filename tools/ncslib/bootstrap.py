"""Packages, configuration and build of the tree when stale (`ncs build`, and before every command)."""
import os
import subprocess
import sys

from .paths import ROOT, build_dir, log


def bootstrap(build_type="RelWithDebInfo", force=False):
    """Packages (installed as root, else the apt command is printed), then configure and build when
    stale (force: let make decide, whatever the stamp says)."""
    if os.environ.get("NCS_NO_BUILD") == "1":  # set by the test suite: the build is already done
        return
    if not os.path.exists(os.path.join(ROOT, "CMakeLists.txt")):
        return  # an installed ncs: nothing to build
    deps = subprocess.run([os.path.join(ROOT, "tools", "deps.sh")])
    if deps.returncode != 0:
        sys.exit(deps.returncode)
    if not os.path.exists(os.path.join(build_dir(), "CMakeCache.txt")):
        run_or_die(["cmake", "-S", ROOT, "-B", build_dir(), f"-DCMAKE_BUILD_TYPE={build_type}"])
    # Asking make whether anything is stale takes 1.4 s on 2 cores: skipped when no file of the
    # tree and no built program changed since the last build that passed (`ncs build` always asks).
    stamp = os.path.join(build_dir(), "ncs-built.stamp")
    sources = tree_fingerprint()
    if not force and _read(stamp) == f"{sources} {built_fingerprint()}":
        return
    jobs = str(max(1, os.cpu_count() or 1))
    run_or_die(["cmake", "--build", build_dir(), "-j", jobs], quiet=True)
    with open(stamp + ".tmp", "w") as f:
        f.write(f"{sources} {built_fingerprint()}")
    os.replace(stamp + ".tmp", stamp)


def _read(path):
    try:
        with open(path) as f:
            return f.read()
    except OSError:
        return None


def _fingerprint(entries):
    import hashlib
    h = hashlib.sha1()
    for e in sorted(entries):
        h.update(e.encode() + b"\0")
    return h.hexdigest()


def tree_fingerprint(root=ROOT):
    """Path, size and mtime of every file of the source tree (build folders, .git, run outputs and
    installed npm modules aside): any edit, added or removed file changes it (about 5 ms)."""
    skip = {".git", "node_modules", "out", "keys", "results", "__pycache__"}
    entries = []
    for d, dirs, files in os.walk(root):
        dirs[:] = [x for x in dirs if x not in skip and not x.startswith("build")]
        for f in files:
            try:
                st = os.stat(os.path.join(d, f))
            except OSError:
                continue
            entries.append(f"{os.path.relpath(os.path.join(d, f), root)}:{st.st_size}:{st.st_mtime_ns}")
    return _fingerprint(entries)


def built_fingerprint():
    """The programs in the build's bin folder and their mtimes (one deleted or rebuilt elsewhere: stale)."""
    b = os.path.join(build_dir(), "bin")
    try:
        names = os.listdir(b)
    except OSError:
        return "none"
    return _fingerprint(f"{n}:{os.stat(os.path.join(b, n)).st_mtime_ns}" for n in names
                        if os.path.isfile(os.path.join(b, n)))


def run_or_die(cmd, quiet=False):
    if quiet:
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        if p.returncode != 0:
            sys.stderr.write(p.stdout[-20000:])
    else:
        p = subprocess.run(cmd)
    if p.returncode != 0:
        log(f"command failed ({p.returncode}): {' '.join(cmd)}")
        sys.exit(p.returncode)
