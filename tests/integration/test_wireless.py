"""The wireless medium (mac: wireless, docs/NETWORKS.md) through the reference run ncs-sim:

- a sweep of the access point's position with the robot standing still: the delivered fraction of
  each direction falls with the distance (monotone within three binomial standard deviations, a
  thousand frames a point), and beyond the sensitivity distance (P_rx < sensitivity) no frame is
  ever delivered: every one is dropped after its last retry (cause `retries`);
- scenarios/wireless_qbot.yaml: the uplink's delivered fraction falls as the robot drives away
  from the access point, the second loop beside the access point loses almost nothing, and takes
  frames from the first (interference: with its loop on its own links the first loop's far
  frames fare better);
- positions are refused where they make no sense (a bad expression, positions on another MAC, a
  downlink bound to the state without its uplink on the medium).
"""
import csv
import math
import os
import sys
import unittest

import yaml

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import ncs_testlib as t  # noqa: E402

QBOT = t.scenario("wireless_qbot.yaml")


def frames(run_dir, medium="air"):
    with open(os.path.join(run_dir, "media", medium + ".csv"), newline="") as f:
        return list(csv.DictReader(f))


def sensitivity_distance(net):
    return net.get("path_loss_d0", 1.0) * 10 ** ((net["tx_power"] - net.get("path_loss_p0", 40.0) - net.get("sensitivity", -85.0))
                                                 / (10 * net["path_loss_exponent"]))


class Wireless(t.RunTestCase):
    SCRATCH = "wireless"

    def sim(self, name, sets=(), scenario=QBOT):
        d = self.scratch.sub(name)
        r = t.run_sim(scenario, d, list(sets))
        self.assertEqual(r.returncode, 0, r.describe())
        return d, r.summary()

    def standing_robot(self):
        """wireless_qbot's air with its first loop alone, the robot at x = 0 (set point 0)."""
        with open(QBOT) as f:
            doc = yaml.safe_load(f)
        doc["loops"] = doc["loops"][:1]
        doc["loops"][0]["controller"]["setpoint"] = 0.0
        doc["clock"]["duration"] = 10.0
        doc["recording"]["transient"] = 5.0
        path = os.path.join(self.scratch.sub("scenarios"), "standing.yaml")
        with open(path, "w") as f:
            yaml.safe_dump(doc, f, sort_keys=False)
        return path, doc["networks"]["air"]

    def test_delivered_fraction_falls_with_distance_and_is_zero_beyond_sensitivity(self):
        scenario, net = self.standing_robot()
        d_max = sensitivity_distance(net)
        self.assertAlmostEqual(d_max, 10 ** 0.5, places=9)  # -25 - 40 + 85 = 20 dB at 40 dB per decade
        distances = [1.0, 2.0, 2.4, 2.6, 2.8, 2.9, 3.0, 3.1, 3.15, 3.2, 3.5, 5.0]
        table = {}
        for dist in distances:
            d, s = self.sim(f"ap-{dist}", [f"loops.0.uplink.network.position_to=[{dist}, 0]"], scenario)
            rows = frames(d)
            for direction in ("uplink", "downlink"):
                mine = [f for f in rows if f["channel"] == f"qbot.{direction}"]
                self.assertGreaterEqual(len(mine), 1000, f"{dist} m: too few {direction} frames")
                ok = sum(f["fate"] == "delivered" for f in mine)
                table[(dist, direction)] = (ok / len(mine), len(mine))
                if dist > d_max:  # beyond the sensitivity distance: nothing, ever; each lost after its retries
                    self.assertEqual(ok, 0, f"{dist} m > {d_max:.3f} m: {direction} frames delivered")
                    self.assertEqual({f["fate"] for f in mine if f["fate"] != "waiting"}, {"retries"}, f"{dist} m")
                    self.assertEqual({int(f["collisions"]) for f in mine if f["fate"] == "retries"},
                                     {1 + int(net.get("max_retries", 3))}, "every attempt lost")
            if dist > d_max:
                self.assertEqual(s["media"][0]["delivered"], 0)
                self.assertEqual(s["media"][0]["drops_by_cause"].get("retries", 0), s["media"][0]["drops"])
        print("\n  distance [m]: delivered uplink / downlink", file=sys.stderr)
        for dist in distances:
            print(f"  {dist:5.2f}: {table[(dist, 'uplink')][0]:.3f} / {table[(dist, 'downlink')][0]:.3f}", file=sys.stderr)
        for direction in ("uplink", "downlink"):
            fr = [table[(dist, direction)] for dist in distances]
            self.assertEqual(fr[0][0], 1.0, f"{direction}: loss at 1 m")
            for (a, na), (b, nb), da, db in zip(fr, fr[1:], distances, distances[1:]):
                sigma = math.sqrt(max(a * (1 - a), b * (1 - b), 1e-4) * (1 / na + 1 / nb))
                self.assertLessEqual(b, a + 3 * sigma, f"{direction}: delivered fraction rose from {da} m ({a:.3f}) to {db} m ({b:.3f})")
            inside = [table[(dist, direction)][0] for dist in distances if dist <= d_max]
            self.assertLess(inside[-1], 0.5, f"{direction}: the slope before the sensitivity distance is missing")
            self.assertGreater(inside[-1], 0.0, f"{direction}: nothing delivered inside the sensitivity distance")

    def test_wireless_qbot_loses_more_as_it_drives_and_the_near_loop_interferes(self):
        d, s = self.sim("qbot")
        rows = frames(d)
        x = {int(r["k"]): float(r["x1"]) for r in csv.DictReader(open(os.path.join(d, "qbot", "state.csv")))}
        up = [(x[int(f["k"])], f["fate"] == "delivered") for f in rows if f["channel"] == "qbot.uplink"]

        def band(lo, hi, frames_=up):
            sel = [ok for dist, ok in frames_ if lo <= dist < hi]
            return sum(sel) / len(sel), len(sel)

        near_band, n1 = band(0.0, 2.0)
        far_band, n2 = band(2.8, 3.5)
        self.assertGreater(n1, 50)
        self.assertGreater(n2, 500)
        self.assertGreater(near_band, 0.95, "close to the access point the uplink should deliver nearly everything")
        self.assertLess(far_band, near_band - 0.2, "far from the access point the uplink should lose frames")
        loops = {lp["name"]: lp for lp in s["loops"]}
        self.assertLess(abs(x[max(x)] - 3.0), 0.5, f"qbot ended at {x[max(x)]}")
        near = [f for f in rows if f["channel"] == "near.uplink"]
        self.assertGreater(sum(f["fate"] == "delivered" for f in near) / len(near), 0.98)
        # Interference: the near loop on its own links leaves the air to qbot.
        d2, _ = self.sim("qbot-alone", ["loops.1.uplink.network.medium=", "loops.1.downlink.network.medium="])
        x2 = {int(r["k"]): float(r["x1"]) for r in csv.DictReader(open(os.path.join(d2, "qbot", "state.csv")))}
        up2 = [(x2[int(f["k"])], f["fate"] == "delivered") for f in frames(d2) if f["channel"] == "qbot.uplink"]
        alone, n3 = band(2.8, 3.5, up2)
        print(f"\n  qbot uplink delivered: below 2 m {near_band:.3f} ({n1}), 2.8-3.5 m {far_band:.3f} ({n2}), "
              f"2.8-3.5 m without the near loop {alone:.3f} ({n3}); final errors "
              f"{ {k: v.get('final_error') for k, v in loops.items()} }", file=sys.stderr)
        self.assertGreater(alone, far_band + 0.02, "the near loop's frames should cost qbot frames")

    def test_bad_positions_are_refused_naming_the_field(self):
        d = self.scratch.sub("bad")
        r = t.run_sim(QBOT, d, ["loops.0.uplink.network.position_from.x=x3"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("loops[0].uplink.network.position_from", r.stderr)
        r = t.run_sim(QBOT, d, ["networks.air.mac=fifo"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("expected no position on a fifo medium", r.stderr)
        r = t.run_sim(QBOT, d, ["loops.0.uplink.network.medium=", "loops.0.uplink.network.position_from=",
                                "loops.0.uplink.network.position_to=", "loops.0.downlink.network.position_to.x=x1"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("loops[0].downlink.network.position_to", r.stderr)
        self.assertIn("expected a fixed position", r.stderr)
        r = t.run_sim(QBOT, d, ["networks.air.max_be=2"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("max_be", r.stderr)


if __name__ == "__main__":
    unittest.main(verbosity=2)
