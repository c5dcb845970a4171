"""Where things are: the source tree (or the installed tree), the build folder, the binaries."""
import os
import shutil
import sys

_TOOLS = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# The source tree (tools/ncslib), or the installed prefix (<prefix>/share/ncs/tools/ncslib).
if (os.path.basename(os.path.dirname(_TOOLS)) == "ncs"
        and os.path.basename(os.path.dirname(os.path.dirname(_TOOLS))) == "share"):
    ROOT = os.path.dirname(os.path.dirname(os.path.dirname(_TOOLS)))
else:
    ROOT = os.path.dirname(_TOOLS)
PYTHON = "/usr/bin/python3"
# Runs go to <source tree>/out, or ./out for an installed ncs.
OUT_BASE = os.path.join(ROOT if os.path.exists(os.path.join(ROOT, "CMakeLists.txt")) else os.getcwd(), "out")


def build_dir():
    """$NCS_BUILD_DIR, else <source tree>/build (read at each call: run_bench and the tests set it)."""
    return os.environ.get("NCS_BUILD_DIR", os.path.join(ROOT, "build"))


def data_path(*parts):
    """A file of the source tree, or of the installed tree (<prefix>/share/ncs/...) for an installed ncs."""
    for base in (ROOT, os.path.join(ROOT, "share", "ncs")):
        p = os.path.join(base, *parts)
        if os.path.exists(p):
            return p
    return os.path.join(ROOT, *parts)


def test_break(name):
    """A negative-control switch (docs/TESTING.md): NCS_TEST_BREAK_<name> set, honoured only by a
    build configured with NCS_TEST_HOOKS (its marker build/ncs-test-hooks); never by an installed ncs."""
    return (bool(os.environ.get("NCS_TEST_BREAK_" + name))
            and os.path.exists(os.path.join(build_dir(), "ncs-test-hooks")))


def log(msg):
    print(f"ncs: {msg}", file=sys.stderr, flush=True)


def binary(name):
    for d in (os.path.join(build_dir(), "bin"), os.path.join(ROOT, "bin")):
        p = os.path.join(d, name)
        if os.access(p, os.X_OK):
            return p
    p = shutil.which(name)
    if p:
        return p
    log(f"cannot find {name} (build first: tools/ncs build)")
    sys.exit(2)
