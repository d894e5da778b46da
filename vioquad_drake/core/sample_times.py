"""Periods of the sensors' periodic events, so that a sample meant to coincide with a plant step
happens at that step and not just after it.

Drake schedules a periodic event at offset + k * period, computed in floating point, and runs a
sensor's unrestricted update before the plant's discrete step only when the two times are
equal. A sample computed a few ulps after the step sees the plant one step (2 ms) later than
its stamp: with period 1 / 20 = 0.05, 3 * 0.05 = 0.15000000000000002 while the plant steps at
75 * 0.002 = 0.15, so at 20 Hz one frame in six showed the world 2 ms late (1 / 30 happens to
round the other way). One ulp below 1 / rate keeps k * period at or below the coincident step
(tests/core/test_sample_times.py checks 10-400 Hz against steps of 1-5 ms); the times then
drift from k / rate by under 1e-11 s in an hour, far below the nanosecond stamps.
"""

import math


def sample_period(rate_hz: float) -> float:
    """The event period for a sensor sampling at `rate_hz`: 1 / rate rounded down by one ulp."""
    return math.nextafter(1.0 / float(rate_hz), 0.0)


def capture_stamp(t: float) -> float:
    """A sample's time as its stamp: the event time to the whole nanosecond (as EuRoC stamps
    it), so that the frame one ulp before 1.0 s is stamped 1.0 and compares equal to the
    times a scenario names (occlusions, faults) and to the IMU's k / rate."""
    return round(float(t) * 1e9) / 1e9
