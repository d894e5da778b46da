"""Touchdown detection and the motors-off cut-off (docs/DESIGN.md, "The mission").

Gear contact shows as the vertical speed near zero while the commanded thrust is below
hover (the controller is still pulling the vehicle down to a reference below the ground),
within `contact_window` of the rest height, held for `hold_time`; the estimated height above the pad below h_r + 5 mm is the backup.
On hardware `vehicle_status.landed` (PX4's land detector) counts as well.
"""

import dataclasses

from vioquad_drake.core.port_types import GRAVITY


@dataclasses.dataclass(frozen=True)
class TouchdownParams:
    rest_height: float            # h_r
    hold_time: float = 0.1        # s
    vz_tolerance: float = 0.05    # m/s
    thrust_fraction: float = 0.95  # "below hover": tau < this * g
    height_margin: float = 0.005  # m, the backup
    contact_window: float = 0.1   # m: gear contact is only believed this close to rest height


def touchdown_step(timer: float, dt: float, v_z: float, tau_command: float,
                   height_above_pad: float, params: TouchdownParams, landed_flag=False):
    """Advance the touchdown timer by dt; returns (timer, touched_down)."""
    # Hovering still with the thrust briefly below hover looks like contact too: only near
    # the ground (by the estimate) is it taken as one.
    near = height_above_pad < params.rest_height + params.contact_window
    contact_like = (near and abs(v_z) < params.vz_tolerance
                    and tau_command < params.thrust_fraction * GRAVITY)
    low = height_above_pad < params.rest_height + params.height_margin
    if contact_like or low or landed_flag:
        timer += dt
    else:
        timer = 0.0
    return timer, timer >= params.hold_time - 1e-9
