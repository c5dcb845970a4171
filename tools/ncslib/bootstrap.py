"""Packages, configuration and build of the tree when stale (`ncs build`, and before every command)."""
import os
import subprocess
import sys

from .paths import ROOT, build_dir, log


def bootstrap(build_type="RelWithDebInfo"):
    """Packages (installed as root, else the apt command is printed), then configure and build when stale."""
    if os.environ.get("NCS_NO_BUILD") == "1":  # set by the test suite: the build is already done
        return
    if not os.path.exists(os.path.join(ROOT, "CMakeLists.txt")):
        return  # an installed ncs: nothing to build
    deps = subprocess.run([os.path.join(ROOT, "tools", "deps.sh")])
    if deps.returncode != 0:
        sys.exit(deps.returncode)
    if not os.path.exists(os.path.join(build_dir(), "CMakeCache.txt")):
        run_or_die(["cmake", "-S", ROOT, "-B", build_dir(), f"-DCMAKE_BUILD_TYPE={build_type}"])
    jobs = str(max(1, os.cpu_count() or 1))
    run_or_die(["cmake", "--build", build_dir(), "-j", jobs], quiet=True)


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
