"""Cheap stand-ins for a simulation run (campaign_exec's injectable `run_fn`), importable by
spawned pool workers and Ray workers. Each is a pure function of the run's overrides, so a
test can predict its result from the spec alone, independently of the campaign code.

The model: the vehicle lands `0.02 s x |mean wind|` from the pad centre (x 2 with
planner.fov false), at 0.3 m/s, upright (3 deg), after flying from the start to the pad at
1 m/s plus 5 s. `faulty_run` adds the drawn faults: see expected_touchdown_speed.
"""

import math
import os
import time
from pathlib import Path

import yaml


def overrides_dict(overrides) -> dict:
    return {o.split("=", 1)[0]: yaml.safe_load(o.split("=", 1)[1]) for o in overrides}


def expected_landing_error(overrides) -> float:
    o = overrides_dict(overrides)
    wx, wy, _ = o["vehicle.wind.mean"]
    scale = 2.0 if o.get("planner.fov") is False else 1.0
    return 0.02 * math.hypot(wx, wy) * scale


def fake_run(spec) -> dict:
    o = overrides_dict(spec.overrides)
    start, pad = o["vehicle.initial_position"], o["pad.position"]
    time_to_land = math.hypot(pad[0] - start[0], pad[1] - start[1]) + 5.0
    return {"landed": True, "landing_error_m": expected_landing_error(spec.overrides),
            "touchdown_speed_mps": 0.3, "time_to_land_s": time_to_land,
            "touchdown_time_s": time_to_land + 1.0, "time_limit_s": 120.0,
            "pad_in_view_fraction": 1.0, "pad_pixel_dist_max_px": 100.0 + o["seed"] % 50,
            "max_tilt_deg": 5.0, "lands_on_pad": True, "seed": o["seed"],
            "touchdown_tilt_deg": 3.0, "touchdown_lateral_speed_mps": 0.05,
            "on_ground_at_end": True, "final_tilt_deg": 1.0, "touchdown_mode": "landing",
            "wall_time_s": 0.01 + 0.001 * os.getpid() % 7}   # a wall time: differs per worker


def expected_touchdown_speed(overrides) -> float:
    """faulty_run's touchdown: 0.3 m/s plus 40 s x |gyro bias step| (rad/s): a step above
    0.005 rad/s lands hard, above 0.0175 rad/s crashes (> 1 m/s)."""
    gyro = overrides_dict(overrides).get("faults.imu_bias_step.gyro", [0.0, 0.0, 0.0])
    return 0.3 + 40.0 * math.sqrt(sum(g * g for g in gyro))


def expected_faulty_error(overrides) -> float:
    """faulty_run's landing error: fake_run's plus 0.5 m x the dropped-frame fraction."""
    drop = overrides_dict(overrides).get("faults.dropped_frame_fraction", 0.0)
    return expected_landing_error(overrides) + 0.5 * drop


def faulty_run(spec) -> dict:
    """fake_run with the faults of the spec's overrides (the model above)."""
    m = fake_run(spec)
    m.update(touchdown_speed_mps=expected_touchdown_speed(spec.overrides),
             landing_error_m=expected_faulty_error(spec.overrides))
    return m


def raising_run(spec) -> dict:
    """Run index 1 raises; the others are fake_run."""
    if spec.index == 1:
        raise RuntimeError(f"simulated failure in run {spec.key}")
    return fake_run(spec)


def sleeping_run(spec) -> dict:
    """Run index 0 takes far longer than any test's timeout."""
    if spec.index == 0:
        time.sleep(60.0)
    return fake_run(spec)


def crashing_run(spec) -> dict:
    """Run index 2 kills its worker process (as a segfault would)."""
    if spec.index == 2:
        os._exit(3)
    return fake_run(spec)


def counting_run(spec) -> dict:
    """fake_run that leaves a file per executed run in $CAMPAIGN_COUNT_DIR."""
    Path(os.environ["CAMPAIGN_COUNT_DIR"], spec.key).touch()
    return fake_run(spec)
