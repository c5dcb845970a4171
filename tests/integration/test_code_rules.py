#!/usr/bin/python3
"""The code rules of tools/code_rules.py hold for the whole tree: C++ formatted by .clang-format,
no product line over 120 columns, no product function over 80 lines, no C++ file including one of
a higher layer, no library of a layer calling into a higher one (the build's link checks). Each
check first finds an
offence planted on purpose (its negative control), so a checker that finds nothing proves
something."""
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

sys.path.insert(0, os.path.join(t.ROOT, "tools"))
import code_rules as rules  # noqa: E402


def cpp_function(lines):
    """A C++ function whose body spans `lines` lines from its opening brace to its closing one,
    with braces inside a string and a comment that must not count."""
    body = ['  const char* s = "}}}";  // {{ not a brace', "  int x = 0;"]
    body += [f"  x += {i};" for i in range(lines - 2 - len(body) - 1)]
    return "\n".join(["int f(int a,", "      int b) {"] + body + ["  return x;", "}", ""])


class CodeRules(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="ncs-integ-code-rules-")
        shutil.copy(os.path.join(t.ROOT, ".clang-format"), cls.tmp)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def write(self, name, text):
        with open(os.path.join(self.tmp, name), "w") as f:
            f.write(text)
        return name

    def test_function_length_check_fires(self):
        ok = self.write("ok.cpp", cpp_function(80))
        long = self.write("long.cpp", cpp_function(81))
        with open(os.path.join(self.tmp, ok)) as f:
            self.assertEqual([n for _, n, _ in rules.cpp_functions(f.read())], [80])
        found = rules.long_functions(self.tmp, [ok, long])
        self.assertEqual(len(found), 1, found)
        self.assertTrue(found[0].startswith("long.cpp:2: function of 81 lines"), found)
        py = self.write("long.py", "def g():\n" + "".join(f"    x{i} = {i}\n" for i in range(80)))
        self.assertEqual(len(rules.long_functions(self.tmp, [py])), 1)
        # Tests and benchmarks are not the product.
        os.makedirs(os.path.join(self.tmp, "tests"), exist_ok=True)
        self.assertEqual(rules.long_functions(self.tmp, [self.write("tests/long.cpp", cpp_function(81))]), [])

    def test_line_length_check_fires(self):
        f = self.write("wide.py", "x = 1\n" + "y = '" + "a" * 120 + "'\n")
        self.assertEqual(rules.long_lines(self.tmp, [f]), ["wide.py:2: 126 columns (at most 120)"])

    def test_format_check_fires(self):
        good = self.write("good.cpp", "int f(int a) { return a + 1; }\n")
        bad = self.write("bad.cpp", "int   f( int a ){return a+1;}\n")
        self.assertEqual(rules.unformatted(self.tmp, [good]), [])
        found = rules.unformatted(self.tmp, [good, bad])
        self.assertEqual(len(found), 1, found)
        self.assertTrue(found[0].startswith("bad.cpp: not formatted"), found)

    def test_layering_check_fires(self):
        """A unit that includes the scenario (upward), and a file in no layer, are found; the same unit
        including a base header (downward) and a node including a unit pass."""
        for d in ("channel", "common", "sensor"):
            os.makedirs(os.path.join(self.tmp, d), exist_ok=True)
        up = self.write("channel/quantizer.cpp", '#include "channel/quantizer.hpp"\n#include "common/expr.hpp"\n'
                        '#include <vector>\n#include "common/scenario.hpp"  // upward\n')
        down = self.write("channel/network.cpp", '#include "channel/network.hpp"\n#include "common/field_text.hpp"\n')
        node = self.write("sensor/sensor_node.cpp", '#include "sensor/sensor_unit.hpp"\n#include "ncs.h"\n')
        stray = self.write("common/stray.hpp", "#pragma once\n")
        self.assertEqual(rules.layering(self.tmp, [down, node]), [])
        found = rules.layering(self.tmp, [up, down, node, stray])
        self.assertEqual(found, ["channel/quantizer.cpp:4: units includes common/scenario.hpp of the higher layer scenario",
                                 "common/stray.hpp: in no layer (tools/code_rules.py LAYERS)"], found)
        # The units may not reach the generated DDS types either.
        dds = self.write("channel/medium.cpp", '#include "ncs.h"\n')
        self.assertEqual(len(rules.layering(self.tmp, [dds])), 1)

    def test_layer_link_check_fires(self):
        """The build's link check of the units layer (cmake/NcsTargets.cmake ncs_layer) links every
        object of ncs_units with the base alone. The same link with a planted units object that calls
        the scenario's find_loop fails on exactly that symbol; with the scenario's library added it
        links (so the failure is the layer, not the planted object)."""
        folder = os.path.join(t.BUILD, "common")
        with open(os.path.join(folder, "CMakeFiles", "ncs_units_link_check.dir", "link.txt")) as f:
            cmd = shlex.split(f.read())
        out = os.path.join(self.tmp, "link_check")
        cmd[cmd.index("-o") + 1] = out

        def link(*extra):  # extra: before the layer's archive (the libraries after it resolve theirs)
            at = next(i for i, a in enumerate(cmd) if "whole-archive" in a)
            return subprocess.run(cmd[:at] + list(extra) + cmd[at:], cwd=folder, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True)
        r = link()
        self.assertEqual(r.returncode, 0, r.stdout)  # the tree keeps the rule
        planted = self.write("planted_unit.cpp", "#include <string>\nnamespace ncs {\nstruct Scenario;\n"
                             "struct LoopConfig;\nconst LoopConfig& find_loop(const Scenario& s, const std::string& name);\n"
                             "const void* planted_upward_call(const Scenario& s) { return &find_loop(s, \"x\"); }\n}\n")
        obj = os.path.join(self.tmp, "planted_unit.o")
        subprocess.run(["c++", "-std=c++17", "-c", os.path.join(self.tmp, planted), "-o", obj], check=True)
        r = link(obj)
        self.assertNotEqual(r.returncode, 0, "a units object calling into the scenario linked without it")
        self.assertIn("undefined reference to `ncs::find_loop(", r.stdout)
        r = link(obj, os.path.join(folder, "libncs_scenario.a"))
        self.assertEqual(r.returncode, 0, r.stdout)

    def test_the_tree_keeps_the_rules(self):
        files = rules.source_files()
        self.assertGreater(len([f for f in files if f.endswith(rules.CPP)]), 100, "the tree's C++ files were not found")
        problems = rules.unformatted(files=files) + rules.long_lines(files=files) + rules.long_functions(files=files)
        problems += rules.layering(files=files)
        self.assertEqual(problems, [], "\n".join(problems[:40]))


if __name__ == "__main__":
    unittest.main(verbosity=2)
