"""The `mission` section of the scenario: what the vehicle does (the scripted flight or the
thesis's search and land) and, on a MAVLink vehicle, who flies the final descent."""

import dataclasses

from vioquad_drake.config.loader import field

FINAL_DESCENTS = ("planner", "px4_precland")


@dataclasses.dataclass
class MissionConfig:
    kind: str = field("scripted", choices=("scripted", "search_and_land"),
                      doc="scripted: hover, waypoints, land; search_and_land: the thesis's")
    takeoff_height: float = field(1.5, min=0.2, max=20.0, doc="take-off to this z in W, m")
    takeoff_speed: float = field(0.5, min=0.05, max=3.0, doc="climb speed, m/s")
    takeoff_delay: float = field(1.0, min=0.0, max=60.0,
                                 doc="rest on the ground, disarmed, before take-off, s (the "
                                     "VIO initialises at rest); both mission kinds")
    hover_time: float = field(2.0, min=0.0, doc="scripted: hover after take-off, s")
    waypoints: list[list[float]] = field(default_factory=list, doc="scripted: x, y, z each")
    cruise_speed: float = field(0.7, min=0.05, max=5.0, doc="scripted: between waypoints, m/s")
    land_on: str = field("pad", choices=("pad", "here"), doc="scripted: the known pad or in place")
    time_limit: float = field(120.0, min=1.0, doc="search_and_land: abort, land in place after, s")
    pad_lost_timeout: float = field(1.0, min=0.05, doc="pad unseen this long: climb, retry, s")
    max_retries: int = field(2, min=0, max=10,
                             doc="climbs to regain a lost pad per landing, and refused plans "
                                 "in a row (recentre or slow down), before abort")
    climb_height: float = field(0.5, min=0.0, max=10.0, doc="climb to regain the view, m")
    fallback_descent_speed: float = field(0.2, min=0.05, max=1.0,
                                          doc="blind descent with no position, m/s")
    final_descent: str = field(
        "planner", choices=FINAL_DESCENTS,
        doc="search_and_land: planner (the thesis's landing plans); px4_precland (vehicle.kind "
            "mavlink only): once the pad is found and its estimate converged, PX4's precision "
            "landing on our LANDING_TARGET flies the descent")

