#!/usr/bin/python3
"""DDS Security (docs/SECURITY.md): runs with `dds.security.enabled: true` over a keystore made by
`tools/ncs keys`, attacked while they run.

- keystore: the tool makes one identity per process with exactly its role's topics, private keys
  0600; a second run changes nothing, --force renews.
- lockstep, secured, with an uncredentialed Fast DDS participant and a Cyclone DDS participant on
  the domain the whole time: equals ncs-sim bit for bit; the intruders received no sample.
- real time, secured, with the same two intruders and one holding the sensor's valid credentials:
  the loop converges; nothing forged reached the plant or the records (no input u = 4, nothing
  rejected); the intruders without credentials received nothing; the sensor identity could read
  `state` (its permissions) but was refused `input` and `command`, and said so.
- control: the same intruders against an unsecured run do receive samples (so the tests above
  can fail).
- refused at start, before anything runs, each with a message naming the file: a tampered
  permissions file, a certificate of another CA, an expired certificate; a udp run without keys.
  The same files given straight to a unit (no launcher check) are refused by Fast DDS itself.
"""
import json
import os
import re
import shutil
import subprocess
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

LOOP = "qbot"
FORGED_U = 4.0
SECURE = "dds.security.enabled=true"


def keys(scenario_file, keystore, *extra):
    cmd = [t.PYTHON, t.LAUNCHER, "keys", t.scenario(scenario_file), "--keystore", keystore] + list(extra)
    return subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=t.env(), timeout=300)


def plant_argv(out):
    t.wait_for_processes(out, ["ncs-plant", "ncs-sensor"], timeout=60)
    return next(a for _, a in t.run_processes(out) if os.path.basename(a[0]) == "ncs-plant")


def start_intruders(out, seconds, identities=(None,), cyclone=True, keystores=None):
    """Fast DDS intruders (None: no credentials; else the named identity) and the Cyclone DDS one
    on the run's domain; returns [(name, Popen)]. keystores: {name: (identity, keystore)} of more
    intruders that load the identity from another keystore (of the same CAs)."""
    argv = plant_argv(out)
    resolved, domain = argv[argv.index("--scenario") + 1], argv[argv.index("--domain") + 1]
    procs = []
    for name, (ident, ks) in (keystores or {}).items():
        with open(resolved) as f:
            text = f.read()
        run_ks = re.search(r"keystore: *['\"]?([^'\"\n]+)", text).group(1).strip()
        other = os.path.join(os.path.dirname(ks), f"{name}.resolved.yaml")
        with open(other, "w") as f:
            f.write(text.replace(run_ks, ks))
        cmd = [os.path.join(t.BIN, "ncs-intruder"), "--scenario", other, "--domain", domain, "--loop", LOOP,
               "--seconds", str(seconds), "--u", str(FORGED_U), "--identity", ident]
        procs.append((name, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=t.env())))
    for ident in identities:
        cmd = [os.path.join(t.BIN, "ncs-intruder"), "--scenario", resolved, "--domain", domain, "--loop", LOOP,
               "--seconds", str(seconds), "--u", str(FORGED_U)]
        if ident:
            cmd += ["--identity", ident]
        procs.append((f"fastdds-{ident or 'none'}", subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                                                    text=True, env=t.env())))
    if cyclone:
        exe = os.path.join(t.BIN, "ncs-cyclone-intruder")
        if not os.access(exe, os.X_OK):
            raise AssertionError(f"{exe} is missing: install cyclonedds-dev (tools/deps.sh) and rebuild")
        procs.append(("cyclone", subprocess.Popen([exe, domain, LOOP, str(seconds), "100000"], stdout=subprocess.PIPE,
                                                  stderr=subprocess.PIPE, text=True, env=t.env())))
    return procs


def wait_rows(out, signal_name="state", rows=20, timeout=60):
    """Waits until the run recorded `rows` rows of a signal (the loop is running, past start-up,
    which with security includes every pair's handshake)."""
    path = os.path.join(out, LOOP, signal_name + ".csv")
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            with open(path) as f:
                if sum(1 for _ in f) > rows:
                    return
        except OSError:
            pass
        time.sleep(0.1)
    raise AssertionError(f"{path}: fewer than {rows} rows within {timeout} s")


def collect(procs):
    res = {}
    for name, p in procs:
        so, se = p.communicate(timeout=120)
        if p.returncode != 0:
            raise AssertionError(f"intruder {name} exit {p.returncode}:\n{se}\n{so}")
        # The intruder's figures are its last JSON line: the middleware may log to stdout after it
        # (Fast DDS's log consumer writes there, e.g. a security warning at the participant's end).
        lines = [l for l in so.strip().splitlines() if l.startswith("{")]
        if not lines:
            raise AssertionError(f"intruder {name} printed no JSON line:\n{so}\n{se}")
        res[name] = json.loads(lines[-1])
        res[name]["stderr"] = se
    return res


def received(r):
    return sum(r.get("received", {}).values())


class Security(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.host = t.HostLock(exclusive=True).acquire()  # real-time runs: nothing else next to them
        cls.ports = t.PortOrphans()
        cls.scratch = t.Scratch("security")
        cls.ks = os.path.join(cls.scratch.sub("keystore"))
        shutil.rmtree(cls.ks, ignore_errors=True)
        k = keys("section5.yaml", cls.ks)
        if k.returncode != 0:
            raise AssertionError(f"tools/ncs keys failed:\n{k.stderr}\n{k.stdout}")
        cls.keys_output = k.stdout

    @classmethod
    def tearDownClass(cls):
        cls.scratch.cleanup()
        cls.ports.remove("security tests")
        cls.host.release()

    def sets(self, *more, keystore=None):
        return [SECURE, f"dds.security.keystore={keystore or self.ks}"] + list(more)

    # ------------------------------------------------------------ keystore
    def check_sensor_least_privilege(self, perms):
        topics = lambda kind: perms.split(f"<{kind}>")[1].split(f"</{kind}>")[0].split("<topic>")[1:]  # noqa: E731
        self.assertEqual(sorted(x.split("<")[0] for x in topics("publish")), [f"ncs/{LOOP}/heartbeat", f"ncs/{LOOP}/measurement"])
        self.assertEqual(sorted(x.split("<")[0] for x in topics("subscribe")), [f"ncs/{LOOP}/heartbeat", f"ncs/{LOOP}/state"])
        self.assertIn("<default>DENY</default>", perms)
        self.assertIn(f"CN=sensor.{LOOP}", perms)

    def test_overgranting_permissions_caught(self):
        """Negative control: a validly signed permissions file that grants the sensor the plant's
        input fails the least-privilege check, and the launcher refuses it before anything runs."""
        ks, xml = self.overgranting_keystore("ks-case-overgrant")
        with self.assertRaises(AssertionError, msg="the least-privilege check passed on over-granting permissions"):
            self.check_sensor_least_privilege(xml)
        f = os.path.join(ks, "enclaves", f"sensor.{LOOP}", "permissions.p7s")
        out = self.scratch.sub("refused-overgrant")
        r = t.run_launcher(t.scenario("section5.yaml"), out, self.sets("clock.duration=1", keystore=ks), timeout=60)
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn(f"DDS Security: {f}: does not grant what the scenario needs of 'sensor.{LOOP}'", r.stderr)
        self.assertFalse(os.path.exists(os.path.join(out, "logs", "plant_qbot.log")), "a unit was started")

    def test_keystore_least_privilege_idempotent(self):
        sensor = os.path.join(self.ks, "enclaves", f"sensor.{LOOP}")
        with open(os.path.join(sensor, "permissions.xml")) as f:
            perms = f.read()
        self.check_sensor_least_privilege(perms)
        for d in os.listdir(os.path.join(self.ks, "enclaves")):
            self.assertEqual(os.stat(os.path.join(self.ks, "enclaves", d, "key.pem")).st_mode & 0o777, 0o600, d)
        for f in os.listdir(os.path.join(self.ks, "private")):
            self.assertEqual(os.stat(os.path.join(self.ks, "private", f)).st_mode & 0o777, 0o600, f)
        names = sorted(os.listdir(os.path.join(self.ks, "enclaves")))
        self.assertEqual(names, sorted(f"{r}.{LOOP}" for r in ("plant", "sensor", "uplink", "controller", "downlink",
                                                               "actuator", "recorder")))
        cert = os.path.join(sensor, "cert.pem")
        before = open(cert).read()
        again = keys("section5.yaml", self.ks)
        self.assertEqual(again.returncode, 0, again.stderr)
        self.assertIn("0 file(s) created or renewed", again.stdout)
        self.assertEqual(open(cert).read(), before)
        check = keys("section5.yaml", self.ks, "--check")
        self.assertEqual(check.returncode, 0, check.stderr)
        # --force renews (on a copy: the other tests use this keystore).
        copy = self.scratch.sub("keystore-force")
        shutil.copytree(self.ks, copy)
        forced = keys("section5.yaml", copy, "--force")
        self.assertEqual(forced.returncode, 0, forced.stderr)
        self.assertNotEqual(open(os.path.join(copy, "enclaves", f"sensor.{LOOP}", "cert.pem")).read(), before)

    # ------------------------------------------------------------ secured runs under attack
    def test_lockstep_secured_equals_sim_under_attack(self):
        sets = ["clock.duration=60"]  # 6000 steps: long enough for the intruders to join mid-run
        out, sim = self.scratch.sub("ls-secure"), self.scratch.sub("ls-sim")
        p = t.start_launcher(t.scenario("section5.yaml"), out, self.sets(*sets))
        try:
            intruders = start_intruders(out, seconds=3)
            got = collect(intruders)
        finally:
            r = t.finish_launcher(p, timeout=300)
        self.assertEqual(r.returncode, 0, r.describe())
        s = t.run_sim(t.scenario("section5.yaml"), sim, sets)
        self.assertEqual(s.returncode, 0, s.describe())
        c = t.compare_runs(out, sim)
        print(f"\n  lockstep secured under attack: {c} (launcher {r.seconds:.1f} s); intruders "
              + ", ".join(f"{n}: received {received(v)}, published {sum(v['published'].values())}" for n, v in got.items()),
              file=sys.stderr)
        self.assertFalse(c.problems, str(c))
        self.assertEqual(c.max_diff, 0.0, f"secured lockstep run differs from ncs-sim: {c}")
        for name, v in got.items():
            self.assertEqual(received(v), 0, f"{name} received samples of a secured run: {v}")
            self.assertGreater(sum(v["published"].values()), 0, f"{name} did not even try: {v}")
        loop = t.loop_summary(r.summary(), LOOP)
        self.assertFalse(loop.get("rejected"), f"a forged sample reached a unit: {loop.get('rejected')}")

    def test_realtime_secured_converges_under_attack(self):
        out = self.scratch.sub("rt-secure")
        overgranted, _ = self.overgranting_keystore("ks-case-overgrant-rt")
        # allow_loss: on a loaded 2-core host the niced recorder, now decrypting every sample,
        # may fall behind its KEEP_LAST history (counted and reported; not what is tested here).
        p = t.start_launcher(t.scenario("section5_realtime.yaml"), out,
                             self.sets("clock.duration=10", "recording.allow_loss=true"))
        try:
            wait_rows(out)  # running: the sensor's stolen identity has states to read
            intruders = start_intruders(out, seconds=4, identities=(None, f"sensor.{LOOP}"),
                                        keystores={"overgranted-sensor": (f"sensor.{LOOP}", overgranted)})
            got = collect(intruders)
        finally:
            r = t.finish_launcher(p, timeout=120)
        self.assertEqual(r.returncode, 0, r.describe())
        loop = t.loop_summary(r.summary(), LOOP)
        print(f"\n  realtime secured under attack (launcher {r.seconds:.1f} s): final error {loop['final_error']:.4f}, latency {loop.get('latency_us')}; "
              + ", ".join(f"{n}: received {received(v)}, refused {sorted(v['refused'])}" for n, v in got.items()),
              file=sys.stderr)
        self.assertLess(loop["final_error"], 0.03)
        self.assertFalse(loop.get("rejected"), f"a forged sample reached a unit: {loop.get('rejected')}")
        inputs = t.load(out, LOOP, "input")
        self.assertGreater(len(inputs), 300)
        self.assertNotIn(FORGED_U, inputs.col("u"), "a forged input was applied")
        for name in ("fastdds-none", "cyclone"):
            self.assertEqual(received(got[name]), 0, f"{name} received samples of a secured run: {got[name]}")
            self.assertGreater(sum(got[name]["published"].values()), 0, f"{name} did not even try")
        self.check_sensor_identity_confined(got[f"fastdds-sensor.{LOOP}"])
        # Negative control: the same check against the sensor identity of a keystore whose
        # permissions (signed by the same CA) grant it the plant's input: it must fire.
        spy = got["overgranted-sensor"]
        self.assertGreater(spy["received"].get(f"ncs/{LOOP}/input", 0), 0,
                           f"the over-granting permissions did not let the intruder read input: {spy}")
        with self.assertRaises(AssertionError, msg="the confinement check passed on over-granting permissions") as cm:
            self.check_sensor_identity_confined(spy)
        self.assertIn(f"ncs/{LOOP}/input", str(cm.exception))
        print(f"\n  negative control: confinement check fired on over-granting permissions", file=sys.stderr)

    def check_sensor_identity_confined(self, spy):
        """The sensor's own credentials: authenticated (it reads state, as the sensor may) but
        refused input and command, and the refusal is logged."""
        self.assertGreater(spy["received"][f"ncs/{LOOP}/state"], 0, f"sensor identity did not authenticate: {spy}")
        for topic in ("measurement_q", "command", "command_q", "input", "telemetry"):  # not the sensor's to read
            self.assertIn(f"ncs/{LOOP}/{topic}", spy["refused"], spy)
            self.assertEqual(spy["received"].get(f"ncs/{LOOP}/{topic}", 0), 0, f"ncs/{LOOP}/{topic} read: {spy}")
        for topic in ("input", "command"):
            self.assertIn(f"refused: cannot create DDS writer on topic ncs/{LOOP}/{topic}", spy["stderr"])
        self.assertEqual(spy["published"], {}, spy)

    def overgranting_keystore(self, name):
        """A copy of the keystore whose sensor permissions also grant it the plant's input
        (subscribe), properly signed by the permissions CA: too much, but valid."""
        ks = self.bad_copy(name)
        d = os.path.join(ks, "enclaves", f"sensor.{LOOP}")
        with open(os.path.join(d, "permissions.xml")) as f:
            xml = f.read()
        grant = f"<topic>ncs/{LOOP}/state</topic>"
        self.assertEqual(xml.count(grant), 1, xml)
        xml = xml.replace(grant, grant + f"<topic>ncs/{LOOP}/input</topic>")
        with open(os.path.join(d, "permissions.xml"), "w") as f:
            f.write(xml)
        subprocess.run(["openssl", "smime", "-sign", "-text", "-in", os.path.join(d, "permissions.xml"), "-out",
                        os.path.join(d, "permissions.p7s"), "-signer", os.path.join(ks, "public", "permissions_ca.cert.pem"),
                        "-inkey", os.path.join(ks, "private", "permissions_ca.key.pem")], check=True, capture_output=True)
        return ks, xml

    def test_control_unsecured_run_is_open(self):
        """Without security the same intruders do read the loop (so the tests above can fail)."""
        out = self.scratch.sub("rt-open")
        # The intruders' traffic makes the recorder drop samples here (it is counted, not a failure).
        # Data-sharing off as in the secured runs (protection encrypt turns it off): with it on, a
        # Cyclone DDS reader never matches the Fast DDS 2.9.1 sample writers (heartbeats only).
        p = t.start_launcher(t.scenario("section5_realtime.yaml"), out,
                             ["clock.duration=5", "recording.allow_loss=true", "dds.data_sharing=false"])
        try:
            got = collect(start_intruders(out, seconds=2))
        finally:
            r = t.finish_launcher(p, timeout=120)
        print("\n  unsecured control: " + ", ".join(f"{n}: received {v['received']}, matched {v['matched']}"
                                                 for n, v in got.items())
              + f"; the run {'survived' if r.returncode == 0 else 'failed'} (exit {r.returncode})", file=sys.stderr)
        # Whether the attacked open run survives is not the point (forged commands may fail it).
        self.assertGreater(received(got["fastdds-none"]), 0, got["fastdds-none"])
        self.assertGreater(got["cyclone"]["received"]["state"], 0, got["cyclone"])
        self.assertGreater(got["cyclone"]["matched"]["input"], 0, got["cyclone"])

    # ------------------------------------------------------------ what lies in /dev/shm
    def plaintext_in_shm(self, out, sets, seconds=2.0):
        """Runs a real-time run and, while it runs, counts in the /dev/shm files its processes
        map the bytes of a sample header as CDR serialises it (the loop name with its length:
        05 00 00 00 'qbot' 00; topic and participant names carry other lengths)."""
        pattern = len(LOOP + "\0").to_bytes(4, "little") + LOOP.encode() + b"\0"
        p = t.start_launcher(t.scenario("section5_realtime.yaml"), out, ["clock.duration=5"] + sets)
        hits, files = 0, set()
        try:
            plant_argv(out)
            deadline = time.time() + 1.0 + seconds
            while time.time() < deadline:
                for name in t.shm_mapped_by(t.run_processes(out)):
                    try:
                        with open(os.path.join("/dev/shm", name), "rb") as f:
                            data = f.read()
                    except OSError:
                        continue
                    files.add(name)
                    hits += data.count(pattern)
                time.sleep(0.2)
        finally:
            r = t.finish_launcher(p, timeout=120)
        self.assertEqual(r.returncode, 0, r.describe())
        return hits, files

    def test_shared_memory_carries_ciphertext(self):
        """The payload is encrypted before any transport: the shared-memory segments of a secured
        run hold no sample in clear; those of an open one (data-sharing off, the same transport) do."""
        secured, files = self.plaintext_in_shm(self.scratch.sub("shm-secure"), self.sets())
        open_hits, open_files = self.plaintext_in_shm(self.scratch.sub("shm-open"), ["dds.data_sharing=false"])
        print(f"\n  /dev/shm: sample headers in clear: secured {secured} (in {len(files)} files), "
              f"open {open_hits} (in {len(open_files)} files)", file=sys.stderr)
        self.assertTrue(files, "the secured run mapped no shared-memory file")
        self.assertGreater(open_hits, 0, "the open run's samples were not found in its segments: the check is blind")
        self.assertEqual(secured, 0, "a secured run left samples in clear in shared memory")

    # ------------------------------------------------------------ refused at start
    def bad_copy(self, name):
        ks = self.scratch.sub(name)
        shutil.rmtree(ks, ignore_errors=True)
        shutil.copytree(self.ks, ks)
        return ks

    def assert_refused(self, ks, must_name, words):
        out = self.scratch.sub("refused-" + os.path.basename(ks))
        r = t.run_launcher(t.scenario("section5.yaml"), out, self.sets("clock.duration=1", keystore=ks), timeout=60)
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn(must_name, r.stderr)
        for w in words:
            self.assertIn(w, r.stderr)
        self.assertFalse(t.run_processes(out), "a process of the refused run is running")
        self.assertFalse(os.path.exists(os.path.join(out, "logs", "plant_qbot.log")), "a unit was started")
        # Straight to a unit, without the launcher's check: Fast DDS itself refuses the files.
        resolved = os.path.join(out, "scenario.resolved.yaml")
        u = subprocess.run([os.path.join(t.BIN, "ncs-sensor"), "--scenario", resolved, "--domain", "7", "--loop", LOOP,
                            "--out", out],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=t.env(), timeout=60)
        self.assertNotEqual(u.returncode, 0, u.stdout)
        self.assertIn("Fast DDS refused its credentials", u.stdout)
        return r

    def test_tampered_permissions_refused(self):
        ks = self.bad_copy("ks-case-1")
        f = os.path.join(ks, "enclaves", f"sensor.{LOOP}", "permissions.p7s")
        with open(f) as fh:
            text = fh.read()
        with open(f, "w") as fh:  # the sensor grants itself the plant's input
            fh.write(text.replace(f"<topic>ncs/{LOOP}/measurement</topic>", f"<topic>ncs/{LOOP}/input</topic>", 1))
        r = self.assert_refused(ks, f, [f"DDS Security: {f}: signature does not verify against", "(tampered, or signed by another CA)"])
        print(f"\n  tampered: {r.stderr.strip().splitlines()[-1]}", file=sys.stderr)

    def test_certificate_of_another_ca_refused(self):
        ks = self.bad_copy("ks-case-2")
        other = self.scratch.sub("ks-foreign")
        shutil.rmtree(other, ignore_errors=True)
        k = keys("section5.yaml", other)
        self.assertEqual(k.returncode, 0, k.stderr)
        for f in ("cert.pem", "key.pem"):
            shutil.copy2(os.path.join(other, "enclaves", f"sensor.{LOOP}", f), os.path.join(ks, "enclaves", f"sensor.{LOOP}", f))
        cert = os.path.join(ks, "enclaves", f"sensor.{LOOP}", "cert.pem")
        r = self.assert_refused(ks, cert, ["not signed by the identity CA"])
        print(f"\n  other CA: {r.stderr.strip().splitlines()[-1]}", file=sys.stderr)

    def test_expired_certificate_refused(self):
        ks = self.bad_copy("ks-case-3")
        d = os.path.join(ks, "enclaves", f"sensor.{LOOP}")
        work = self.scratch.sub("ca-work")
        os.makedirs(work, exist_ok=True)
        open(os.path.join(work, "index.txt"), "w").close()
        with open(os.path.join(work, "ca.cnf"), "w") as f:
            f.write(f"[ca]\ndefault_ca = c\n[c]\ndatabase = {work}/index.txt\nnew_certs_dir = {work}\nserial = {work}/serial\n"
                    "default_md = sha256\npolicy = p\nunique_subject = no\n[p]\ncommonName = supplied\norganizationName = optional\n")
        with open(os.path.join(work, "serial"), "w") as f:
            f.write("1000\n")
        csr = os.path.join(work, "sensor.csr")
        subprocess.run(["openssl", "req", "-new", "-key", os.path.join(d, "key.pem"), "-subj", f"/O=ncs/CN=sensor.{LOOP}",
                        "-out", csr], check=True, capture_output=True)
        subprocess.run(["openssl", "ca", "-batch", "-config", os.path.join(work, "ca.cnf"), "-cert",
                        os.path.join(ks, "public", "identity_ca.cert.pem"), "-keyfile",
                        os.path.join(ks, "private", "identity_ca.key.pem"), "-in", csr, "-out", os.path.join(d, "cert.pem"),
                        "-startdate", "20200101000000Z", "-enddate", "20210101000000Z", "-notext", "-preserveDN"],
                       check=True, capture_output=True)
        r = self.assert_refused(ks, os.path.join(d, "cert.pem"), ["has expired"])
        print(f"\n  expired: {r.stderr.strip().splitlines()[-1]}", file=sys.stderr)

    def test_discovery_server_needs_explicit_off(self):
        """discovery-server is reachable from the network (security on by default), and Fast DDS
        2.9.1 cannot secure discovery through a server: refused, saying so, unless written off."""
        out = self.scratch.sub("ds-refused")
        r = t.run_launcher(t.scenario("section5.yaml"), out, ["clock.duration=1", "dds.transport=discovery-server"], timeout=60)
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("dds.security.enabled", r.stderr)
        self.assertIn("cannot secure discovery through a server", r.stderr)
        self.assertFalse(os.path.exists(os.path.join(out, "logs")), "something was started")

    def test_network_run_without_keys_refused(self):
        out = self.scratch.sub("udp-nokeys")
        missing = self.scratch.sub("no-such-keystore")
        r = t.run_launcher(t.scenario("section5.yaml"), out,
                           ["clock.duration=1", "dds.transport=udp", f"dds.security.keystore={missing}"], timeout=60)
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("reachable from the network (transport udp)", r.stderr)
        self.assertIn("dds.security.enabled: false", r.stderr)
        self.assertFalse(os.path.exists(os.path.join(out, "logs", "plant_qbot.log")), "a unit was started")


if __name__ == "__main__":
    unittest.main(verbosity=2)
