"""What every part of the benchmark shares: the repository, the durations of each mode, the targets, log()."""
import os
import sys
import time

ROOT = os.environ.get("NCS_ROOT") or os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
PYTHON = "/usr/bin/python3"

# Durations per mode. Lockstep durations are simulated seconds (T = 10 ms: 100 steps per second).
MODES = {
    "smoke": dict(pp_samples=2000, pp_warmup=200, ring_samples=1000, ring_warmup=100, chain_s=2.0, chain_warmup_s=0.3,
                  lockstep_s=3.0, realtime_s=2.0, scaling_lockstep_s=1.0, scaling_realtime_s=1.5, order_s=1.0,
                  scaling=[1, 4, 16, 64], scaling_realtime=[1, 4, 16], udp_emulator=False, per_role_1=False),
    "quick": dict(pp_samples=20000, pp_warmup=1000, ring_samples=10000, ring_warmup=500, chain_s=10.0, chain_warmup_s=1.0,
                  lockstep_s=60.0, realtime_s=10.0, scaling_lockstep_s=10.0, scaling_realtime_s=10.0, order_s=10.0,
                  scaling=[1, 4, 16, 64], scaling_realtime=[1, 4, 16, 64], udp_emulator=True, per_role_1=True),
    "full": dict(pp_samples=100000, pp_warmup=2000, ring_samples=50000, ring_warmup=1000, chain_s=60.0, chain_warmup_s=1.0,
                 lockstep_s=200.0, realtime_s=60.0, scaling_lockstep_s=30.0, scaling_realtime_s=30.0, order_s=30.0,
                 scaling=[1, 4, 16, 64], scaling_realtime=[1, 4, 16, 64], udp_emulator=True, per_role_1=True),
}
SECTIONS = ["raw", "study", "lockstep", "realtime", "scaling", "order", "fidelity"]
# Run only when named in --only (not part of the default set nor of --smoke).
OPTIONAL_SECTIONS = ["security"]
RING_HOPS = 6     # plant -> sensor -> uplink -> controller -> downlink -> actuator -> plant
CHAIN_HOPS = 4    # sensor -> uplink -> controller -> downlink -> actuator

TARGETS = {
    "per_hop_overhead_max_ratio": 1.25,
    "lockstep_throughput_min_ratio": 0.8,
    "realtime_1khz_p99_max_ratio": 1.25,
    "realtime_1khz_deadline_misses": 0,
    "scaling_p99_16_over_1_max": 2.0,
    "rss_mb_max": 30.0,
    "recording_on_off_min_ratio": 0.95,
    "raw_best_of_os_floor_min": 0.35,
    "lockstep_vs_best_raw_min": 0.9,
}


T_START = time.time()


def log(msg):
    print(f"run_bench: [{time.time() - T_START:6.1f} s] {msg}", file=sys.stderr, flush=True)
