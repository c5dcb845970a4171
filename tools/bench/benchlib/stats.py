"""Percentiles and summaries of samples."""
import math


def percentile(values, p):
    """As common/records.cpp: linear interpolation between closest ranks."""
    if not values:
        return None
    v = sorted(values)
    idx = p / 100.0 * (len(v) - 1)
    lo = int(math.floor(idx))
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (v[hi] - v[lo]) * (idx - lo)


def stats(values):
    if not values:
        return {"count": 0, "mean": None, "p50": None, "p90": None, "p99": None, "p999": None, "max": None, "min": None}
    return {"count": len(values), "mean": sum(values) / len(values), "p50": percentile(values, 50),
            "p90": percentile(values, 90), "p99": percentile(values, 99), "p999": percentile(values, 99.9),
            "max": max(values), "min": min(values)}


def ratio(a, b):
    if a is None or b is None or b == 0:
        return None
    return a / b
