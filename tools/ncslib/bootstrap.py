"""Packages, configuration and build of the tree when stale (`ncs build`, and before every command).
The build shows its progress (make's [NN%] lines: one line rewritten in place on a terminal, one line
per 5 % or 30 s otherwise; everything make printed is in build/ncs-build.log); `ncs main` builds only
the programs of a Section V run (MAIN_TARGETS), the rest waits for `ncs build` or `ncs test`."""
import os
import re
import subprocess
import sys
import threading
import time

from .paths import ROOT, build_dir, log

# The programs one Section V run (`ncs main`) starts or reads, as one target of the top CMakeLists.txt
# (the plan, the loop's processes, the recorder, the summary after a failure, the Theorem 1 bound).
MAIN_TARGETS = ("ncs-main-programs",)

build_seconds = [0.0]  # the time this process spent configuring and building (the command's total names it)


def bootstrap(build_type="RelWithDebInfo", force=False, targets=None):
    """Packages (installed as root, else the apt command is printed), then configure and build when
    stale (force: let make decide, whatever the stamp says). targets: build only these programs
    (and what they need); None: everything."""
    if os.environ.get("NCS_NO_BUILD") == "1":  # set by the test suite: the build is already done
        return
    if not os.path.exists(os.path.join(ROOT, "CMakeLists.txt")):
        return  # an installed ncs: nothing to build
    deps = subprocess.run([os.path.join(ROOT, "tools", "deps.sh")])
    if deps.returncode != 0:
        sys.exit(deps.returncode)
    t0 = time.monotonic()
    if not os.path.exists(os.path.join(build_dir(), "CMakeCache.txt")):
        run_or_die(["cmake", "-S", ROOT, "-B", build_dir(), f"-DCMAKE_BUILD_TYPE={build_type}"])
    # Asking make whether anything is stale takes 1.4 s on 2 cores: skipped when no file of the
    # tree and no built program changed since the last build that passed (`ncs build` always asks).
    # A build of some targets has its own stamp; a whole build's stamp stands for every subset.
    stamps = [stamp_path(None)] + ([stamp_path(targets)] if targets else [])
    sources = tree_fingerprint()
    if not force and any(_read(s) == f"{sources} {built_fingerprint()}" for s in stamps):
        return
    jobs = str(max(1, os.cpu_count() or 1))
    if targets and os.path.exists(os.path.join(build_dir(), "Makefile")):
        # make looks a target up before it regenerates the build files: regenerate first (a target new
        # in a CMakeLists.txt edited since), which takes no time when no CMake file changed.
        run_or_die(["cmake", "--build", build_dir(), "--target", "cmake_check_build_system"], quiet=True)
    cmd = ["cmake", "--build", build_dir(), "-j", jobs] + (["--target"] + list(targets) if targets else [])
    what = "the programs of a Section V run" if tuple(targets or ()) == MAIN_TARGETS else \
        (", ".join(targets) if targets else "everything")
    run_build(cmd, what)
    with open(stamps[-1] + ".tmp", "w") as f:
        f.write(f"{sources} {built_fingerprint()}")
    os.replace(stamps[-1] + ".tmp", stamps[-1])
    build_seconds[0] += time.monotonic() - t0
    if targets:
        log("built only what this command needs; `tools/ncs build` builds the rest (tests, benchmarks, examples)")


def stamp_path(targets):
    """build/ncs-built.stamp for a whole build, build/ncs-built-<hash of the targets>.stamp for a subset."""
    if not targets:
        return os.path.join(build_dir(), "ncs-built.stamp")
    return os.path.join(build_dir(), f"ncs-built-{_fingerprint(targets)[:12]}.stamp")


def minutes(seconds):
    """'4 m 12 s', or '12.3 s' under a minute."""
    if seconds < 60:
        return f"{seconds:.1f} s"
    return f"{int(seconds // 60)} m {int(seconds % 60):02d} s"


PROGRESS_RE = re.compile(r"^\[\s*(\d+)%\]\s+(.*)$")


def progress_step(text):
    """A make progress line's step, short: 'compiling channel/medium.cpp', 'linking ncs-plant'."""
    m = re.match(r"Building \w+ object (\S+?)/CMakeFiles/[^/]+\.dir/(\S+)\.o$", text)
    if m:
        return "compiling " + os.path.normpath(os.path.join(m.group(1), m.group(2).replace("__/", "../")))
    m = re.match(r"Linking \w+ (?:static library|executable|shared library) (\S+)$", text)
    if m:
        return "linking " + os.path.basename(m.group(1))
    return text[:70]


class Progress:
    """Shows a build's progress from make's output lines: on a terminal one line rewritten in place,
    else a line whenever the percentage moved by 5 or 30 s passed (a CI log stays short). tick():
    the same line with the time, while a long compile prints nothing."""

    def __init__(self, what, stream=sys.stderr):
        self.what, self.stream = what, stream
        self.tty = stream.isatty()
        self.t0 = time.monotonic()
        self.shown_pct, self.shown_t, self.width = -100, self.t0, 0
        self.pct, self.step = 0, "starting"
        self.lock = threading.Lock()

    def line(self, text):
        m = PROGRESS_RE.match(text.rstrip("\n"))
        if m:
            with self.lock:
                self.pct, self.step = int(m.group(1)), progress_step(m.group(2))
                self.show(force=False)

    def tick(self):
        with self.lock:
            self.show(force=True)

    def show(self, force):
        pct, now = self.pct, time.monotonic()
        if not self.tty and not force and pct < self.shown_pct + 5 and now - self.shown_t < 30:
            return
        if not self.tty and force and now - self.shown_t < 30:
            return
        msg = f"ncs: building {self.what} [{pct:3d}%] {minutes(now - self.t0)}  {self.step}"
        if self.tty:
            cols = max(40, _columns() - 1)
            self.stream.write("\r" + msg[:cols].ljust(self.width))
            self.width = min(len(msg), cols)
            self.stream.flush()
        else:
            self.shown_pct, self.shown_t = pct, now
            self.stream.write(msg + "\n")
            self.stream.flush()

    def done(self, ok):
        if self.tty and self.width:
            self.stream.write("\r" + " " * self.width + "\r")
        log(f"build of {self.what} {'done' if ok else 'failed'} in {minutes(time.monotonic() - self.t0)}")


def _columns():
    try:
        return os.get_terminal_size(sys.stderr.fileno()).columns
    except OSError:
        return 100


def run_build(cmd, what):
    """Runs the build, showing its progress; make's whole output goes to build/ncs-build.log, and its
    tail to stderr when the build fails."""
    logpath = os.path.join(build_dir(), "ncs-build.log")
    progress = Progress(what)
    with open(logpath, "w") as logf:
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, errors="replace")
        ended = threading.Event()

        def ticks():  # a compile of a minute prints nothing: the time goes on showing
            while not ended.wait(1.0 if progress.tty else 5.0):
                progress.tick()
        ticker = threading.Thread(target=ticks, daemon=True)
        ticker.start()
        for text in p.stdout:
            logf.write(text)
            progress.line(text)
        p.wait()
        ended.set()
        ticker.join()
    progress.done(p.returncode == 0)
    if p.returncode != 0:
        with open(logpath, errors="replace") as f:
            sys.stderr.write(f.read()[-20000:])
        log(f"command failed ({p.returncode}): {' '.join(cmd)} (whole output: {logpath})")
        sys.exit(p.returncode)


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
