"""`timing_stats`: the summary of a set of wall times that bench.json and `vioquad vio`'s report
give (median, p95, p99 and the count, in milliseconds)."""


def timing_stats(samples_s) -> dict:
    """Median and p95 (and p99, n) of wall times given in seconds, in milliseconds."""
    import numpy as np
    ms = np.asarray(samples_s, dtype=float) * 1e3
    return {"median": float(np.median(ms)), "p95": float(np.percentile(ms, 95)),
            "p99": float(np.percentile(ms, 99)), "n": int(len(ms))}
