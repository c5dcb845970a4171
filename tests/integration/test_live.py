"""Live view in a real browser (docs/LIVE.md): Debian's chromium, headless, loads the page of
`ncs run --live` during a real-time run (Section V Case I at 100 Hz) and of `ncs view` during and
after it: the DOM names the loop and shows a current `k = N` that grows between two loads, the
units' states and, at the end, the run's status; a run whose controller is killed shows
"failed" and the reason on the page. The server answers on 127.0.0.1 and refuses connections on
another address of the host (a dummy interface with a private address, created in this test's
own network namespace). Screenshots go to $NCS_TEST_OUTPUT/test_live or <build>/test-output/test_live.
"""
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import unittest
import urllib.request

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

SCENARIO = t.scenario("section5_realtime.yaml")
BRIDGE = t.scenario("section5_bridge.yaml")
SHOTS = os.path.join(os.environ.get("NCS_TEST_OUTPUT") or os.path.join(t.BUILD, "test-output"), "test_live")
# A private address of a dummy (or veth) interface (this test's network namespace only, never routed).
OTHER_ADDR = "10.213.47.1"
URL_RE = re.compile(r"live view: (http://127\.0\.0\.1:(\d+)/)")
K_RE = re.compile(r"loop (\w+)\s+k = (\d+)")


def chromium(args, timeout=60):
    """Headless chromium with a throw-away profile, in its own session (killed whole on a
    timeout, helpers included); returns its stdout. Two retries after a timeout: a 2-core host
    shared with builds can starve it. A load takes ~2 s on a quiet host and 5 to 30 s on a loaded
    one; a load that hangs (it happens now and then, the whole suite's CPU beside it) never ends,
    so 60 s per attempt (it was 120: a hang cost two minutes of the suite)."""
    for attempt in (1, 2, 3):
        home = tempfile.mkdtemp(prefix="ncs-chromium-")
        # No background services: a load takes a few seconds less on 2 cores. (Not
        # --single-process: faster still, but it hung now and then.)
        cmd = [shutil.which("chromium") or "chromium", "--headless", "--disable-gpu", "--no-first-run",
               f"--user-data-dir={home}/profile", "--hide-scrollbars", "--window-size=1400,1150",
               "--disable-extensions", "--disable-background-networking", "--disable-component-update",
               "--disable-sync", "--no-default-browser-check", "--disable-default-apps", "--mute-audio",
               "--disable-features=Translate,MediaRouter,OptimizationHints,AutofillServerCommunication"]
        if os.geteuid() == 0:
            cmd.append("--no-sandbox")
        p = subprocess.Popen(cmd + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env=dict(os.environ, HOME=home), start_new_session=True)
        try:
            out, err = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.communicate()
            sys.stderr.write(f"[chromium timed out after {timeout} s (attempt {attempt})]\n")
            continue
        finally:
            shutil.rmtree(home, ignore_errors=True)
        if p.returncode != 0:
            raise AssertionError(f"chromium failed ({p.returncode}): {err[-2000:]}")
        return out
    raise AssertionError(f"chromium did not finish within {timeout} s, three times: {' '.join(args)}")


def dump_dom(url):
    # The page fetches its data after the load event. Virtual time stands still while a fetch is
    # pending, so the budget is a number of polls (50 ms each), each a real round trip: 10.
    return chromium(["--virtual-time-budget=500", "--dump-dom", url])


def screenshot(url, name):
    os.makedirs(SHOTS, exist_ok=True)
    path = os.path.join(SHOTS, name)
    if os.path.exists(path):
        os.remove(path)
    # The same budget as dump_dom: with 1000 (20 polls) chromium hung twice in a row on a fresh
    # CI-like machine while 500 never did.
    chromium(["--virtual-time-budget=500", f"--screenshot={path}", url])
    return path


def loop_k(dom, loop="qbot"):
    ks = [int(k) for name, k in K_RE.findall(dom) if name == loop]
    if not ks:
        raise AssertionError(f"no 'loop {loop}  k = N' in the page:\n{dom[:3000]}")
    return ks[0]


def get_json(url):
    with urllib.request.urlopen(url + "api/data?since=0", timeout=10) as r:
        return json.load(r)


def wait_url(p, timeout=60.0):
    """The live view's URL from the launcher's stderr (`--live 0`: a free port)."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        with open(p.ncs_files[3]) as f:
            m = URL_RE.search(f.read())
        if m:
            return m.group(1), int(m.group(2))
        if p.poll() is not None:
            break
        time.sleep(0.1)
    with open(p.ncs_files[3]) as f:
        raise AssertionError(f"no 'live view: URL' from the launcher:\n{f.read()[-3000:]}")


def wait_for(pred, timeout, what):
    deadline = time.time() + timeout
    while time.time() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(0.2)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def png_colours(path):
    """Number of distinct colours of a PNG (a blank or text-only page has few; plotted lines many)."""
    import matplotlib.image as mpimg
    img = mpimg.imread(path)
    flat = img.reshape(-1, img.shape[-1])
    return len({tuple(px) for px in flat[::7]})


def start_view(out):
    cmd = [t.PYTHON, t.LAUNCHER, "view", out, "--port", "0"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=t.env())
    line = ""
    deadline = time.time() + 30
    while time.time() < deadline:
        line = p.stderr.readline()
        m = re.search(r"live view: (http://127\.0\.0\.1:(\d+)/)", line)
        if m:
            return p, m.group(1)
        if not line and p.poll() is not None:
            break
    p.kill()
    raise AssertionError(f"ncs view printed no URL (last line {line!r}, exit {p.poll()})")


def stop_view(p):
    p.send_signal(signal.SIGINT)
    try:
        p.wait(10)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
    p.stdout.close()
    p.stderr.close()


class LiveView(t.RunTestCase):
    SCRATCH = "live"
    EXCLUSIVE = True  # a real-time run with a browser next to it: nothing else on the host

    def test_realtime_run_live_and_view(self):
        out = self.scratch.sub("rt")
        # 120 s of wall time: a chromium load takes 5 to 30 s on a loaded 2-core host.
        p = t.start_launcher(SCENARIO, out, sets=["clock.duration=120"], extra=["--live", "0", "--live-keep", "300"])
        view = None
        try:
            url, port = wait_url(p)
            # The page answers on 127.0.0.1 and nowhere else: a connection to another address of
            # this host is refused.
            self.assert_loopback_only(port)
            wait_for(lambda: (get_json(url)["loops"][0]["k"] or 0) > 10, 60, "the loop to start (k > 10)")
            # `ncs view` of the same folder while the run writes it: k grows there too. Loads in
            # the order view, live, live, view: each pair is two loads a few seconds apart.
            view, vurl = start_view(out)
            v1 = loop_k(dump_dom(vurl))
            dom1 = dump_dom(url)
            k1 = loop_k(dom1)
            dom2 = dump_dom(url)
            k2 = loop_k(dom2)
            v2 = loop_k(dump_dom(vurl))
            stop_view(view)
            view = None
            print(f"\n  live page: k = {k1}, then k = {k2}; ncs view: k = {v1}, then k = {v2}", file=sys.stderr)
            self.assertLess(v2, 12000, "the run ended before the last load (chromium too slow on this host?)")
            self.assertIn('id="loop-qbot"', dom2)
            self.assertIn("section5-realtime", dom2)
            self.assertGreater(k2, k1, "k did not increase between two loads of the live page")
            self.assertGreater(v2, v1, "k did not increase between two loads of `ncs view` during the run")
            self.assertIn("run: running", dom2)
            for role in ("plant", "sensor", "uplink", "controller", "downlink", "actuator"):
                self.assertRegex(dom2, rf"{role}: (ready|running)", f"unit {role} not shown running")
            for chart in ("x(t) and the set point", "u = Q2(v)", "theta_hat", "||z^q||", "latency", "bits per sample",
                          "deadline misses"):
                self.assertIn(chart, dom2.replace("&amp;", "&"))
            self.assertIn("<canvas", dom2)  # dygraphs drew
            shot = screenshot(url, "live_realtime.png")
            self.assertGreater(png_colours(shot), 50, f"{shot}: the page looks blank")
            print(f"  screenshot {shot}", file=sys.stderr)
            # The end: the page shows the end state (the launcher keeps serving for --live-keep s).
            end = wait_for(lambda: (lambda d: d if d["status"] != "running" else None)(get_json(url)), 240,
                           "the run to end on the live page")
            self.assertEqual(end["status"], "ok", end.get("reason"))
            dom = dump_dom(url)
            self.assertIn("run: ok", dom)
            self.assertGreaterEqual(loop_k(dom), 11990)  # 120 s at 100 Hz: k = 12000 at the end
            self.assertRegex(dom, r"controller: done")
            p.send_signal(signal.SIGINT)  # Ctrl-C while it keeps serving: it stops, the run's exit code stands
        finally:
            if view:
                stop_view(view)
            r = t.finish_launcher(p, timeout=120)
        self.assertEqual(r.returncode, 0, r.describe())
        self.assertEqual(r.summary()["status"], "ok")

        # `ncs view` of the finished run: the same page from the files.
        view, vurl = start_view(out)
        try:
            dom = dump_dom(vurl)
            self.assertIn("run: ok", dom)
            self.assertIn('id="loop-qbot"', dom)
            self.assertEqual(loop_k(dom), t.load(out, "qbot", "measurement").last("k"))
            self.assertRegex(dom, r"actuator: done")
            shot = screenshot(vurl, "view_finished.png")
            self.assertGreater(png_colours(shot), 50, f"{shot}: the page looks blank")
        finally:
            stop_view(view)

    def test_failed_run_shows_reason(self):
        """The controller killed with SIGKILL mid-run: the page says failed, names it and why."""
        out = self.scratch.sub("failed")
        p = t.start_launcher(SCENARIO, out, sets=["clock.duration=30"], extra=["--live", "0", "--live-keep", "300"])
        try:
            url, _ = wait_url(p)
            wait_for(lambda: (get_json(url)["loops"][0]["k"] or 0) > 100, 60, "k > 100")
            pid = t.wait_for_processes(out, ["ncs-controller"])["ncs-controller"]
            os.kill(pid, signal.SIGKILL)
            end = wait_for(lambda: (lambda d: d if d["status"] != "running" else None)(get_json(url)), 60,
                           "the failed run on the live page")
            self.assertEqual(end["status"], "failed")
            self.assertIn("controller/qbot failed (killed by signal SIGKILL)", end["reason"])
            dom = dump_dom(url)
            self.assertIn("run: failed", dom)
            self.assertIn("controller/qbot failed (killed by signal SIGKILL)", dom)
            self.assertRegex(dom, r"controller: failed")
            screenshot(url, "live_failed.png")
            p.send_signal(signal.SIGINT)
        finally:
            r = t.finish_launcher(p, timeout=120)
        self.assertEqual(r.returncode, 1, r.describe())

    def test_bridge_run_shows_base(self):
        """With the bridge (simulated Kobuki base): the base's speed and battery, live (the JSON the
        page polls) and on the page (chromium on `ncs view` of the run). No browser runs next to
        the bridge: on a loaded 2-core host a starting chromium starves the bridge's serial thread
        past its guard's 150 ms hang timeout, with or without the live view (docs/LIVE.md)."""
        out = self.scratch.sub("bridge")
        p = t.start_launcher(BRIDGE, out, sets=["clock.duration=20"], extra=["--live", "0", "--live-keep", "300"])
        try:
            url, _ = wait_url(p)
            d = wait_for(lambda: (lambda d: d if len(d["loops"][0]["series"]["base_speed"]["points"]) > 50 else None)(
                get_json(url)), 60, "the base's rows")
            self.assertTrue(d["loops"][0]["bridge"])
            self.assertEqual(d["loops"][0]["units"]["bridge"]["state"], "running")
            bat = d["loops"][0]["series"]["battery"]["points"]
            self.assertTrue(bat and all(abs(b[1] - 16.5) < 0.05 for b in bat), bat[:5])  # ncs-kobuki-sim: 16.5 V
            wait_for(lambda: max(abs(q[2] or 0) for q in get_json(url)["loops"][0]["series"]["base_speed"]["points"])
                     > 0.1, 30, "the base to move (measured speed > 0.1 m/s)")
            end = wait_for(lambda: (lambda d: d if d["status"] != "running" else None)(get_json(url)), 120,
                           "the end of the bridge run")
            self.assertEqual(end["status"], "ok", end.get("reason"))
            p.send_signal(signal.SIGINT)
        finally:
            r = t.finish_launcher(p, timeout=120)
        self.assertEqual(r.returncode, 0, r.describe())
        base = t.load(out, "qbot", "base")
        self.assertGreater(len(base), 0.9 * 20 * 50)  # one row per feedback packet (50 Hz) for 20 s
        # The measured speed follows the commanded one (the simulator's wheels, max 0.5 m/s^2).
        self.assertGreater(max(v for v in base.col("speed_meas") if v == v), 0.3)  # the first row has none (NaN)
        view, vurl = start_view(out)
        try:
            dom = dump_dom(vurl)
            self.assertIn("base speed (bridge)", dom)
            self.assertIn("base battery", dom)
            self.assertIn("run: ok", dom)
            screenshot(vurl, "view_bridge.png")
        finally:
            stop_view(view)

    def test_bad_options(self):
        for extra, msg in ((["--live", "70000"], "expected a TCP port 0..65535"),
                           (["--live", "0", "--live-bind", "localhost:1"], "--live-bind 'localhost:1': expected an IP address"),
                           (["--live-bind", "127.0.0.1x"], "--live-bind")):
            out = self.scratch.sub("bad")
            r = t.run_launcher(SCENARIO, out, extra=extra, timeout=60)
            self.assertEqual(r.returncode, 2, r.describe())
            self.assertIn(msg, r.stderr)
            self.assertEqual(t.run_processes(out), [])
        # A port already taken: a clear error before anything starts.
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        try:
            out = self.scratch.sub("busy")
            r = t.run_launcher(SCENARIO, out, extra=["--live", str(s.getsockname()[1])], timeout=60)
            self.assertEqual(r.returncode, 2, r.describe())
            self.assertIn("cannot listen on 127.0.0.1", r.stderr)
            self.assertFalse(os.path.exists(os.path.join(out, "logs")), "processes were started")
        finally:
            s.close()

    def assert_loopback_only(self, port):
        if not os.environ.get("NCS_LIVE_NETNS"):
            self.fail("this test needs its own network namespace (as root it re-executes itself in one)")
        # A dummy interface, or a veth pair where the kernel has no dummy module.
        if subprocess.run(["ip", "link", "add", "ncslive0", "type", "dummy"], stderr=subprocess.DEVNULL).returncode != 0:
            subprocess.run(["ip", "link", "add", "ncslive0", "type", "veth", "peer", "name", "ncslive1"], check=True)
            subprocess.run(["ip", "link", "set", "ncslive1", "up"], check=True)
        try:
            subprocess.run(["ip", "addr", "add", OTHER_ADDR + "/24", "dev", "ncslive0"], check=True)
            subprocess.run(["ip", "link", "set", "ncslive0", "up"], check=True)
            with socket.create_connection(("127.0.0.1", port), timeout=5):
                pass
            with self.assertRaises(ConnectionRefusedError, msg=f"the live view answers on {OTHER_ADDR}"):
                with socket.create_connection((OTHER_ADDR, port), timeout=5):
                    pass
            # The address is really this host's: another listener on it is reachable.
            probe = socket.socket()
            probe.bind((OTHER_ADDR, 0))
            probe.listen(1)
            with socket.create_connection(probe.getsockname(), timeout=5):
                pass
            probe.close()
        finally:
            subprocess.run(["ip", "link", "del", "ncslive0"])


if __name__ == "__main__":
    if os.geteuid() == 0 and not os.environ.get("NCS_LIVE_NETNS") and shutil.which("unshare"):
        # Its own network namespace, also under `tools/ncs test` (whose namespace the other tests
        # share): the dummy interface of assert_loopback_only exists only in it.
        script = "ip link set lo up && ip link set lo multicast on && exec \"$@\""
        os.execvpe("unshare", ["unshare", "-n", "--", "sh", "-c", script, "sh", t.PYTHON, os.path.abspath(__file__)]
                   + sys.argv[1:], dict(os.environ, NCS_IN_NETNS="1", NCS_LIVE_NETNS="1"))
    unittest.main(verbosity=2)
