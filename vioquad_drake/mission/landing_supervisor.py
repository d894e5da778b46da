"""`LandingSupervisor`: the mission of Figure 4.2 as a LeafSystem over `supervisor_logic`.

Inputs `state_estimate` (13), `pad_estimate`, `plan_status`, `vehicle_status`, `control` (4, the
command actually sent, for touchdown), `source` (1, StateSourceSwitch's state source).
Outputs `request` (PlanRequest, to FovMinSnapPlanner), `vehicle_command` (3: [arm, offboard,
land], land LAND_AUTOPILOT in autopilot_land, LAND_PRECISION in px4_precland), `mode` (1, an
index into port_types.MODES). Every mode change and its reason, and the events that change no
mode, stay in the Context's `SupervisorMemory.log` (`events(context)`), written out as
mission_events.json.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from vioquad_drake.core.port_types import (CONTROL_SIZE, LAND_AUTOPILOT, LAND_NONE,
                                           LAND_PRECISION, STATE_SIZE, VEHICLE_COMMAND_SIZE,
                                           PadEstimate, PlanRequest, PlanStatus, VehicleStatus,
                                           mode_code)
from vioquad_drake.mission.supervisor_logic import (SupervisorConfig, SupervisorInputs,
                                                    SupervisorMemory, supervisor_step)


def vehicle_command(mem: SupervisorMemory) -> list:
    """[arm, offboard, land]: offboard always asked for; land once the autopilot is to land
    (LAND_PRECISION: with its precision landing)."""
    land = LAND_PRECISION if mem.precision_land else LAND_AUTOPILOT if mem.land else LAND_NONE
    return [1.0 if mem.armed else 0.0, 1.0, land]


class LandingSupervisor(LeafSystem):
    def __init__(self, config: SupervisorConfig, rate_hz: float = 50.0):
        super().__init__()
        self._config = config
        self._dt = 1.0 / rate_hz
        self._state_in = self.DeclareVectorInputPort("state_estimate", STATE_SIZE)
        self._pad_in = self.DeclareAbstractInputPort("pad_estimate", AbstractValue.Make(PadEstimate()))
        self._plan_in = self.DeclareAbstractInputPort("plan_status", AbstractValue.Make(PlanStatus()))
        self._vehicle_in = self.DeclareAbstractInputPort("vehicle_status",
                                                         AbstractValue.Make(VehicleStatus()))
        self._control_in = self.DeclareVectorInputPort("control", CONTROL_SIZE)
        self._source_in = self.DeclareVectorInputPort("source", 1)
        self._memory = self.DeclareAbstractState(AbstractValue.Make(SupervisorMemory()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=self._dt, offset_sec=0.0,
                                                    update=self._update)
        ticket = {self.abstract_state_ticket(self._memory)}
        self.DeclareAbstractOutputPort(
            "request", lambda: AbstractValue.Make(PlanRequest()),
            lambda c, out: out.set_value(self._mem(c).request), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "vehicle_command", VEHICLE_COMMAND_SIZE,
            lambda c, out: out.SetFromVector(vehicle_command(self._mem(c))),
            prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "mode", 1, lambda c, out: out.SetFromVector([mode_code(self._mem(c).mode)]),
            prerequisites_of_calc=ticket)

    def _mem(self, context) -> SupervisorMemory:
        return context.get_abstract_state(self._memory).get_value()

    def _inputs(self, context) -> SupervisorInputs:
        x = self._state_in.Eval(context)
        u = self._control_in.Eval(context)
        return SupervisorInputs(
            t=context.get_time(), x=np.array(x), pad=self._pad_in.Eval(context),
            plan=self._plan_in.Eval(context), vehicle=self._vehicle_in.Eval(context),
            tau_command=float(u[0]) if np.isfinite(u[0]) else 0.0,
            source=int(self._source_in.Eval(context)[0]))

    def _update(self, context, state):
        memory = supervisor_step(self._mem(context), self._inputs(context), self._config, self._dt)
        state.get_mutable_abstract_state(self._memory).set_value(memory)

    def events(self, context) -> tuple:
        """(t, mode, why) of every mode change so far in this (the supervisor's) Context."""
        return self._mem(context).log

    def write_figures(self, root_context, arrays, out):
        """mission_events.json from the Context of the diagram the supervisor is in."""
        import json
        events = self.events(self.GetMyContextFromRoot(root_context))
        (out / "mission_events.json").write_text(json.dumps(
            [{"t": t, "mode": m, "why": why} for t, m, why in events], indent=1) + "\n")
