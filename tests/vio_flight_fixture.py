"""The VIO tests' rendered flight: diagrams/vio_flight.yaml (rest 1 s on the ground, take off,
the waypoint search) simulated for 30 s with GtsamVio closing the loop, recorded with
`vioquad sim --record-euroc`. Rendering it is most of the VIO tests' time, so conftest.py
makes it once per session."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from vioquad_drake.core.paths import DIAGRAMS_DIR

DURATION_S = 30.0


@dataclasses.dataclass
class VioFlight:
    euroc: Path              # the EuRoC ASL folder (mav0/...)
    run: Path                # vioquad sim's outputs: summary.json, log.npz, vio_frames.tum
    summary: dict
    log: dict                # log.npz arrays

    @property
    def start_pose(self):
        """(position, yaw) the online VIO started from: its output before initialising."""
        from vioquad_drake.core.rotations import quat_to_yaw
        x = self.log["state_estimate"][0]
        return x[0:3], quat_to_yaw(x[6:10])


def record(out: Path):
    from vioquad_drake.cli import main
    code = main(["sim", str(DIAGRAMS_DIR / "vio_flight.yaml"), "--out", str(out / "run"),
                 "--duration", str(DURATION_S), "--record-euroc", str(out / "euroc"), "--quiet"])
    assert code == 0, f"vioquad sim exited with {code}"
    (out / "done").write_text("ok\n")


def vio_flight_recording(tmp_path_factory) -> VioFlight:
    keep = os.environ.get("VIOQUAD_VIO_FLIGHT")
    out = Path(keep) if keep else tmp_path_factory.mktemp("vio_flight")
    if not (out / "done").exists():
        out.mkdir(parents=True, exist_ok=True)
        record(out)
    log = dict(np.load(out / "run" / "log.npz", allow_pickle=False))
    summary = json.loads((out / "run" / "summary.json").read_text())
    return VioFlight(euroc=out / "euroc", run=out / "run", summary=summary, log=log)


def start_arg(flight) -> str:
    position, yaw = flight.start_pose
    return ",".join(f"{v:.12g}" for v in (*position, yaw))


def replay_args(flight):
    """The online run's start pose and its scenario's sensors: an exact replay."""
    return ["--start", start_arg(flight), "--scenario", str(flight.run / "scenario.yaml"),
            "--scenario-sensors"]
