"""Fly a scenario's diagram against a flight controller over MAVLink, in real time.

The scenario's vehicle must be `mavlink`. The run: open the link (URL from the scenario or
--mavlink, as pymavlink's: udpin:0.0.0.0:14540, /dev/ttyTHS0,921600), wait for the autopilot's
heartbeat and telemetry, request message rates, stream idle setpoints for
vehicle.mavlink.preflight_stream_s (PX4 accepts OFFBOARD only after a second of them), then
simulate the diagram at real-time rate 1.0, reporting the lag behind the wall clock. In SITL
lockstep (vehicle.mavlink.lockstep) the peer's simulated clock drives the diagram instead.
--spawn-peer starts tools/fake_px4.py on 127.0.0.1 for the scenario (SITL without PX4).

Writes DIR/summary.json, log.npz, flight.png, scenario.yaml as `vioquad sim` does (on hardware
`true_state` is the autopilot's own estimate: there is no ground truth), and DIR/fly.json: link,
TIMESYNC latency, lag, setpoint rate and the interface's events.
"""

import argparse
import json
import sys
from pathlib import Path

from vioquad_drake.commands.sim import check_output_dir, load, show_progress


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument("scenario", help="scenario YAML or packaged scenario's name, with "
                        "vehicle.kind: mavlink")
    parser.add_argument("--mavlink", metavar="URL", help="connection, e.g. udpin:0.0.0.0:14540 "
                        "or /dev/ttyTHS0,921600 (default: the scenario's vehicle.mavlink.url)")
    parser.add_argument("--out", default="out/fly", help="output directory (default: out/fly)")
    parser.add_argument("--duration", type=float, help="seconds (default: scenario's)")
    parser.add_argument("--seed", type=int, help="seed for the diagram's random sources")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a scenario key")
    parser.add_argument("--spawn-peer", action="store_true",
                        help="start tools/fake_px4.py on 127.0.0.1 (SITL without PX4)")
    parser.add_argument("--meshcat", action="store_true", help="serve Meshcat live (prints URL)")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument("--inject-stall", metavar="T,S", help="real time: stall the diagram "
                        "for S s at diagram time T (tests skip-ahead and the handover)")


def run(args) -> int:
    from vioquad_drake.config.loader import ScenarioError
    if args.mavlink:
        args.overrides = list(args.overrides) + [f"vehicle.mavlink.url={args.mavlink}"]
    scenario = load(args)
    out = Path(args.out)
    check_output_dir(out)
    if scenario.vehicle.kind != "mavlink":
        raise ScenarioError(f"{args.scenario}: key 'vehicle.kind': `vioquad fly` needs 'mavlink', "
                            f"got '{scenario.vehicle.kind}' (use `vioquad sim`)")
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import Meshcat, MeshcatParams
        meshcat = Meshcat(MeshcatParams(host="localhost"))
        print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr)
    stall = None
    if args.inject_stall:
        try:
            stall = tuple(float(v) for v in args.inject_stall.split(","))
            assert len(stall) == 2 and stall[1] >= 0
        except (ValueError, AssertionError):
            raise ScenarioError(f"--inject-stall: expected T,S (seconds), got "
                                f"{args.inject_stall!r}") from None
    from vioquad_drake.stack.fly import fly
    summary, report = fly(scenario, out, spawn_peer=args.spawn_peer, meshcat=meshcat,
                          progress=show_progress(args), stall=stall)
    print(json.dumps({**{k: summary[k] for k in ("scenario", "sim_time_s", "landed",
                                                 "landing_error_m", "touchdown_speed_mps")},
                      **{k: report[k] for k in ("latency_ms", "lag_max_s", "lag_p95_s",
                                                "setpoint_rate_hz", "setpoint_rate_min_1s_hz",
                                                "setpoint_gap_max_s", "link_lost_at")},
                      "skips": len(report["skips"]), "handovers": report["handovers"]}))
    return 0


