"""The wireless medium (mac: wireless, docs/NETWORKS.md) through the reference run ncs-sim:

- a sweep of the access point's position with the robot standing still: the delivered fraction of
  each direction falls with the distance (monotone within three binomial standard deviations, a
  thousand frames a point); in a quiet band every frame arrives up to the sensitivity distance and
  beyond it (P_rx < sensitivity) none is ever delivered: each is dropped after its last retry
  (cause `retries`);
- scenarios/wireless_qbot.yaml: the uplink's delivered fraction falls as the robot drives away
  from the access point, the second loop beside the access point loses almost nothing, and takes
  frames from the first (interference: standing 3 m away, the first loop delivers more when the
  second is on its own links);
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

    def standing_robot(self, loops=1):
        """wireless_qbot's air with its first loop (and the near loop: loops=2), the robot at x = 0
        (set point 0), the access point where the test puts it."""
        with open(QBOT) as f:
            doc = yaml.safe_load(f)
        doc["loops"] = doc["loops"][:loops]
        doc["loops"][0]["controller"]["setpoint"] = 0.0
        doc["clock"]["duration"] = 10.0
        doc["recording"]["transient"] = 5.0
        folder = self.scratch.sub("scenarios")
        os.makedirs(folder, exist_ok=True)
        path = os.path.join(folder, f"standing{loops}.yaml")
        with open(path, "w") as f:
            yaml.safe_dump(doc, f, sort_keys=False)
        return path, doc["networks"]["air"]

    def test_delivered_fraction_falls_with_distance(self):
        """The noisy band of wireless_qbot: the SINR's slope, a thousand frames a point."""
        scenario, net = self.standing_robot()
        distances = [1.0, 2.0, 2.5, 2.75, 3.0, 3.25, 3.5, 3.75, 4.0, 4.5, 6.0]
        table = {}
        for dist in distances:
            d, _ = self.sim(f"ap-{dist}", [f"loops.0.uplink.network.position_to=[{dist}, 0]"], scenario)
            rows = frames(d)
            for direction in ("uplink", "downlink"):
                mine = [f for f in rows if f["channel"] == f"qbot.{direction}"]
                self.assertGreaterEqual(len(mine), 1000, f"{dist} m: too few {direction} frames")
                table[(dist, direction)] = (sum(f["fate"] == "delivered" for f in mine) / len(mine), len(mine))
        print("\n  distance [m]: delivered uplink / downlink", file=sys.stderr)
        for dist in distances:
            print(f"  {dist:5.2f}: {table[(dist, 'uplink')][0]:.3f} / {table[(dist, 'downlink')][0]:.3f}", file=sys.stderr)
        for direction in ("uplink", "downlink"):
            fr = [table[(dist, direction)] for dist in distances]
            self.assertEqual(fr[0][0], 1.0, f"{direction}: loss at 1 m")
            for (a, na), (b, nb), da, db in zip(fr, fr[1:], distances, distances[1:]):
                sigma = math.sqrt(max(a * (1 - a), b * (1 - b), 1e-4) * (1 / na + 1 / nb))
                self.assertLessEqual(b, a + 3 * sigma, f"{direction}: delivered fraction rose from {da} m ({a:.3f}) to {db} m ({b:.3f})")
            self.assertLess(fr[-1][0], 0.05, f"{direction}: still delivering at {distances[-1]} m")
            self.assertTrue(any(0.2 < f < 0.8 for f, _ in fr), f"{direction}: no point on the slope")

    def test_no_frame_is_delivered_beyond_the_sensitivity_distance(self):
        """A quiet band (-100 dBm): the SINR is 15 dB at the sensitivity, so the link holds up to
        d_max and ends there: inside every frame arrives, beyond none, each dropped after its
        last retry (or at the radio's full buffer while the retries last)."""
        scenario, net = self.standing_robot()
        net = dict(net, noise_floor=-100.0)
        d_max = sensitivity_distance(net)
        self.assertAlmostEqual(d_max, 10.0, places=9)  # -25 - 40 + 85 = 20 dB at 20 dB per decade
        for dist in (0.98 * d_max, 1.02 * d_max, 1.5 * d_max, 3 * d_max):
            d, s = self.sim(f"quiet-{dist:.2f}", [f"loops.0.uplink.network.position_to=[{dist!r}, 0]",
                                                 "networks.air.noise_floor=-100"], scenario)
            m = s["media"][0]
            for direction in ("uplink", "downlink"):
                mine = [f for f in frames(d) if f["channel"] == f"qbot.{direction}"]
                self.assertGreaterEqual(len(mine), 1000)
                ok = sum(f["fate"] == "delivered" for f in mine)
                if dist < d_max:
                    self.assertEqual(ok, len(mine), f"{dist:.2f} m < {d_max} m: {direction} frames lost")
                    continue
                self.assertEqual(ok, 0, f"{dist:.2f} m > {d_max} m: {direction} frames delivered")
                gone = [f for f in mine if f["fate"] not in ("waiting", "queue_full")]
                self.assertGreater(len(gone), 100)
                self.assertEqual({f["fate"] for f in gone}, {"retries"}, f"{dist:.2f} m")
                self.assertEqual({int(f["collisions"]) for f in gone}, {1 + int(net.get("max_retries", 3))}, "every attempt lost")
            if dist > d_max:
                self.assertEqual(m["delivered"], 0)
                self.assertGreater(m["drops_by_cause"].get("retries", 0), 0)

    def test_wireless_qbot_loses_more_as_it_drives_and_the_near_loop_interferes(self):
        d, s = self.sim("qbot")
        rows = frames(d)
        with open(os.path.join(d, "qbot", "state.csv"), newline="") as f:
            x = {int(r["k"]): float(r["x1"]) for r in csv.DictReader(f)}
        up = [(x[int(f["k"])], f["fate"] == "delivered") for f in rows if f["channel"] == "qbot.uplink"]

        def band(lo, hi):
            sel = [ok for dist, ok in up if lo <= dist < hi]
            return sum(sel) / len(sel), len(sel)

        near_band, n1 = band(0.0, 2.0)
        far_band, n2 = band(2.8, 3.5)
        self.assertGreater(n1, 50)
        self.assertGreater(n2, 500)
        self.assertGreater(near_band, 0.85, "close to the access point the uplink should deliver nearly everything")
        self.assertLess(far_band, near_band - 0.2, "far from the access point the uplink should lose frames")
        loops = {lp["name"]: lp for lp in s["loops"]}
        self.assertLess(abs(x[max(x)] - 3.0), 0.5, f"qbot ended at {x[max(x)]}")
        near = [f for f in rows if f["channel"] == "near.uplink"]
        self.assertGreater(sum(f["fate"] == "delivered" for f in near) / len(near), 0.9)
        # Interference, at equal positions: qbot standing 3 m from the access point, with the near
        # loop on the air and on its own links.
        scenario, _ = self.standing_robot(loops=2)
        on_air = {}
        for case, sets in (("shared", []), ("alone", ['loops.1.uplink.network.medium=""', 'loops.1.downlink.network.medium=""'])):
            d2, _ = self.sim(f"standing-{case}", ["loops.0.uplink.network.position_to=[3.0, 0]"] + sets, scenario)
            mine = [f for f in frames(d2) if f["channel"] == "qbot.uplink"]
            on_air[case] = (sum(f["fate"] == "delivered" for f in mine) / len(mine), len(mine))
        print(f"\n  qbot uplink delivered: below 2 m {near_band:.3f} ({n1}), 2.8-3.5 m {far_band:.3f} ({n2}); standing at 3 m "
              f"{on_air['shared'][0]:.3f} with the near loop on the air, {on_air['alone'][0]:.3f} without; final errors "
              f"{ {k: v.get('final_error') for k, v in loops.items()} }", file=sys.stderr)
        (a, na), (b, nb) = on_air["alone"], on_air["shared"]
        sigma = math.sqrt(max(a * (1 - a), b * (1 - b)) * (1 / na + 1 / nb))
        self.assertGreater(a - b, 3 * sigma, "the near loop's frames should cost qbot frames")

    def test_bad_positions_are_refused_naming_the_field(self):
        d = self.scratch.sub("bad")
        r = t.run_sim(QBOT, d, ["loops.0.uplink.network.position_from.x=x3"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("loops[0].uplink.network.position_from", r.stderr)
        r = t.run_sim(QBOT, d, ["networks.air.mac=fifo"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("expected no position on a fifo medium", r.stderr)
        r = t.run_sim(QBOT, d, ['loops.0.uplink.network.medium=""', 'loops.0.uplink.network.position_from=""',
                                'loops.0.uplink.network.position_to=""', "loops.0.downlink.network.position_to.x=x1"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("loops[0].downlink.network.position_to", r.stderr)
        self.assertIn("expected a fixed position", r.stderr)
        r = t.run_sim(QBOT, d, ["networks.air.max_be=2"])
        self.assertEqual(r.returncode, 2, r.describe())
        self.assertIn("max_be", r.stderr)


if __name__ == "__main__":
    unittest.main(verbosity=2)
