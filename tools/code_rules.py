#!/usr/bin/python3
"""The project's code rules, checked (tests/integration/test_code_rules.py runs them in the suite):

  tools/code_rules.py [--fix]

- C++ is formatted by .clang-format (Debian 12's clang-format 14); --fix rewrites the files.
- No line of the product's C++ or Python is longer than 120 columns.
- No function of the product (C++ or Python; tests, examples and benchmarks aside) is longer than
  80 lines: from the line of its opening brace (C++) or `def` (Python) to its end.
- The C++ product is in layers (LAYERS below, docs/ARCHITECTURE.md "Layers"): a file includes only
  files of its own layer or of the layers below it, and every product file has a layer.

Exit 0 when every rule holds, else 1 with one line per offence (file:line: what).
"""
import ast
import os
import re
import shutil
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MAX_COLUMNS = 120
MAX_FUNCTION_LINES = 80
CPP = (".cpp", ".hpp", ".h", ".c", ".cc")
# Not the product: tests and their fixtures (the attackers and the bad-sample injector of the
# security and input tests, never installed), the benchmark programs, the external examples, and
# what the build generates.
NOT_PRODUCT = ("tests/", "tools/bench/", "examples/", "build/", "idl/generated/", "tools/cyclone/",
               "tools/inject_main.cpp", "tools/intruder_main.cpp")


def source_files(root=ROOT):
    """The files git tracks and the new ones it does not ignore (a file not yet added is checked too),
    else every file under root; relative paths."""
    try:
        out = subprocess.run(["git", "-C", root, "ls-files", "--cached", "--others", "--exclude-standard"],
                             capture_output=True, text=True, check=True).stdout
        files = [f for f in out.splitlines() if os.path.isfile(os.path.join(root, f))]
    except (OSError, subprocess.CalledProcessError):
        files = [os.path.relpath(os.path.join(d, f), root) for d, _, fs in os.walk(root) for f in fs
                 if "/.git" not in d and "/build" not in d]
    return sorted(files)


def is_python(root, f):
    if f.endswith(".py"):
        return True
    if "." in os.path.basename(f) or not os.path.isfile(os.path.join(root, f)):
        return False
    with open(os.path.join(root, f), "rb") as fh:
        first = fh.readline()
    return first.startswith(b"#!") and b"python" in first


def product(files):
    return [f for f in files if not f.startswith(NOT_PRODUCT)]


# ---------------------------------------------------------------- C++ function lengths
_STRING = re.compile(r'R"(?P<d>[^(\s]*)\((?:.|\n)*?\)(?P=d)"|"(?:\\.|[^"\\\n])*"|\'(?:\\.|[^\'\\\n])*\'')
_COMMENT = re.compile(r"//[^\n]*|/\*(?:.|\n)*?\*/")
_NOT_FUNCTION = re.compile(r"^\s*(if|for|while|switch|else|do|try|catch|namespace|class|struct|enum|union|extern)\b"
                           r"|=\s*\{\s*$|^\s*[}{]|\]\s*(\([^()]*(\([^()]*\))*[^()]*\))?\s*(mutable\s*)?(->[^{]*)?\{\s*$"
                           r"|^\s*(return|case|default)\b")


def _blank(m):
    """A string literal or comment as spaces, its newlines kept (braces inside it do not count)."""
    return re.sub(r"[^\n]", " ", m.group(0))


def cpp_functions(text):
    """(first line, number of lines, signature) of every function body of C++ source `text`: a
    block opened at the end of a line that closes a parameter list (')', a const/override/noexcept
    qualifier or a constructor's initializer), lambdas and control statements aside."""
    clean = _COMMENT.sub(_blank, _STRING.sub(_blank, text))
    lines = clean.split("\n")
    out, i = [], 0
    while i < len(lines):
        line = lines[i].rstrip()
        if (line.endswith("{") and ")" in line and not _NOT_FUNCTION.search(line)):
            depth, j = 0, i
            while j < len(lines):
                depth += lines[j].count("{") - lines[j].count("}")
                if depth <= 0:
                    break
                j += 1
            out.append((i + 1, j - i + 1, text.split("\n")[i].strip()))
            i = j + 1  # nested functions (a local class's methods) count with their enclosing one
            continue
        i += 1
    return out


def python_functions(text):
    """(first line, number of lines, name) of every function of Python source `text`."""
    return [(n.lineno, n.end_lineno - n.lineno + 1, n.name) for n in ast.walk(ast.parse(text))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]


def long_functions(root=ROOT, files=None, limit=MAX_FUNCTION_LINES):
    out = []
    for f in product(files if files is not None else source_files(root)):
        path = os.path.join(root, f)
        if f.endswith(CPP):
            with open(path, errors="replace") as fh:
                found = cpp_functions(fh.read())
        elif is_python(root, f):
            with open(path, errors="replace") as fh:
                found = python_functions(fh.read())
        else:
            continue
        out += [f"{f}:{line}: function of {n} lines (at most {limit}): {what}" for line, n, what in found if n > limit]
    return out


def long_lines(root=ROOT, files=None, limit=MAX_COLUMNS):
    out = []
    for f in product(files if files is not None else source_files(root)):
        if not (f.endswith(CPP) or is_python(root, f)):
            continue
        with open(os.path.join(root, f), errors="replace") as fh:
            for n, line in enumerate(fh, 1):
                if len(line.rstrip("\n")) > limit:
                    out.append(f"{f}:{n}: {len(line.rstrip())} columns (at most {limit})")
    return out


# ---------------------------------------------------------------- layers
# The C++ product's layers, lowest first: (name, what lives there, the files: fnmatch patterns of
# paths, the generated IDL headers by name). A file is in the first layer that matches it.
LAYERS = [
    ("base", "no scenario, no unit: expressions, the config archive, text helpers, queues, the MCAP format, "
     "the real-time setup",
     ["common/expr.*", "common/config_archive.hpp", "common/field_text.hpp", "common/enum_names.hpp",
      "common/cli_args.hpp", "common/mpmc_queue.hpp", "common/roles.hpp", "common/sample_flags.hpp", "common/mcap.*",
      "common/realtime_setup.*", "common/security_config.hpp", "common/clock_config.*", "common/topics.hpp",
      "common/monotonic.hpp"]),
    ("units", "the units of Fig. 1 without DDS: their maths, configs and input checks",
     ["common/sample_check.*", "common/lateness.hpp", "common/hold_queue.hpp",
      "sensor/sensor_config.hpp", "sensor/sensor_model.hpp", "sensor/sensor_unit.hpp",
      "actuator/actuator_config.hpp", "actuator/actuator_model.hpp", "actuator/actuator_unit.hpp",
      "plant/plant_config.hpp", "plant/plant_model.*", "plant/plant_unit.hpp",
      "controller/controller_config.hpp", "controller/backstepping.*", "controller/gains.*",
      "controller/theorem1.*", "controller/controller_unit.*",
      "channel/channel_config.hpp", "channel/medium_config.hpp", "channel/quantizer.*", "channel/network.*",
      "channel/medium.*", "channel/medium_positions.*", "channel/medium_unit.*", "channel/wireless.*",
      "channel/realtime_link.hpp",
      "bridge/bridge_config.hpp", "bridge/base_safety.hpp", "bridge/bridge_unit.*", "bridge/kobuki/*",
      "bridge/kobuki_sim/base_simulator.*"]),
    ("scenario", "the run description composed of the units' configs", ["common/scenario*"]),
    ("records", "what a run leaves: record types, CSV, the summary; the reference run (ncs-sim's loop)",
     ["common/records.*", "sim/reference_run.*"]),
    ("dds", "the middleware: participants, QoS, the process runtime, record taps, security; the generated types",
     ["common/dds_*", "common/sample_fields.hpp", "ncs.h", "ncsPubSubTypes.h", "ncs_idl_text.hpp", "ncs_types.h"]),
    ("processes", "the nodes and the programs' mains",
     ["*/*_node.*", "*/main.cpp", "*/*_main.cpp", "bridge/kobuki_sim/sim_main.cpp", "tools/*.cpp"]),
]
_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.M)


def layer_of(path):
    """The index of path's layer in LAYERS, or None."""
    import fnmatch
    for i, (_, _, patterns) in enumerate(LAYERS):
        if any(fnmatch.fnmatchcase(path, p) for p in patterns):
            return i
    return None


def layering(root=ROOT, files=None):
    """Includes of a higher layer, and product C++ files in no layer."""
    out = []
    for f in product(files if files is not None else source_files(root)):
        if not f.endswith(CPP):
            continue
        mine = layer_of(f)
        if mine is None:
            out.append(f"{f}: in no layer (tools/code_rules.py LAYERS)")
            continue
        with open(os.path.join(root, f), errors="replace") as fh:
            text = fh.read()
        for m in _INCLUDE.finditer(text):
            theirs = layer_of(m.group(1))
            if theirs is not None and theirs > mine:
                line = text.count("\n", 0, m.start()) + 1
                out.append(f"{f}:{line}: {LAYERS[mine][0]} includes {m.group(1)} of the higher layer "
                           f"{LAYERS[theirs][0]}")
    return out


# ---------------------------------------------------------------- clang-format
def clang_format():
    exe = shutil.which("clang-format-14") or shutil.which("clang-format")
    if not exe:
        raise SystemExit("code_rules: clang-format is not installed (apt-get install clang-format; tools/deps.sh)")
    return exe


def unformatted(root=ROOT, files=None, fix=False):
    """The C++ files clang-format (with root's .clang-format) would change; rewritten with fix."""
    cpp = [f for f in (files if files is not None else source_files(root)) if f.endswith(CPP)
           and not f.startswith(("build/", "idl/generated/"))]
    out = []
    for k in range(0, len(cpp), 50):
        batch = cpp[k:k + 50]
        cmd = [clang_format(), "--style=file"] + (["-i"] if fix else ["--dry-run", "--Werror"])
        p = subprocess.run(cmd + batch, cwd=root, capture_output=True, text=True)
        if p.returncode != 0 and not fix:
            out += sorted({m.group(1) for m in re.finditer(r"^(\S+?):\d+:\d+: error", p.stderr, re.M)}) or [p.stderr]
    return [f"{f}: not formatted as .clang-format says (tools/code_rules.py --fix)" for f in out]


def main(argv):
    fix = "--fix" in argv
    problems = unformatted(fix=fix) + long_lines() + long_functions() + layering()
    for p in problems:
        print(p)
    print(f"code rules: {len(problems)} offence(s)", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
