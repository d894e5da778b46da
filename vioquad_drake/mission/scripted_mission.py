"""`ScriptedMission`: the foundation's mission, without perception.

Take off, hover, fly the scenario's waypoints (stopping at each), then land - on the pad at
its known (scenario) pose, or in place - and disarm at touchdown. It flies on whatever
`state_estimate` it is given. The search-and-land flow of the thesis (Figure 4.2) is
`LandingSupervisor`; this one is for `hover.yaml`, hardware first flights and tests.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from vioquad_drake.core.port_types import (CONTROL_SIZE, KIND_LANDING, KIND_SEARCH, KIND_TAKEOFF,
                                           STATE_SIZE, VEHICLE_COMMAND_SIZE, mode_code)
from vioquad_drake.core.references import (HoverReference, boundary_value_reference, line_reference,
                                           rest_to_rest_reference, segment_duration)
from vioquad_drake.core.rotations import quat_to_yaw
from vioquad_drake.mission.touchdown import TouchdownParams, touchdown_step
from vioquad_drake.vehicle.world import pad_pose

_IDLE, _TAKEOFF, _HOVER, _WAYPOINTS, _LANDING, _LANDED = (
    mode_code(m) for m in ("idle", "takeoff", "hover", "waypoints", "landing", "landed"))


def landing_end_state(pad_position, rest_height: float, margin: float, v_land: float,
                      pad_velocity=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(4, 3): the plan's end above the pad, descending at v_land."""
    end = np.zeros((4, 3))
    end[0] = np.asarray(pad_position, dtype=float) + [0.0, 0.0, rest_height + margin]
    end[1] = np.asarray(pad_velocity, dtype=float) + [0.0, 0.0, -v_land]
    return end


class ScriptedMission(LeafSystem):
    """Inputs `state_estimate` (13), `control` (4). Outputs `reference`, `vehicle_command` (3),
    `mode` (1, an index into port_types.MODES)."""

    def __init__(self, mission, planner, pad, rest_height: float, rate_hz: float = 50.0):
        """`mission`: MissionConfig; `planner`: PlannerConfig (its landing speeds); `pad`:
        PadConfig (where `land_on: pad` lands)."""
        super().__init__()
        self._mission = mission
        self._planner = planner
        X_WA = pad_pose(pad)
        self._pad_position = X_WA.translation()
        self._pad_yaw = pad.yaw
        self._touchdown = TouchdownParams(rest_height=rest_height)
        self._rest_height = rest_height
        self._dt = 1.0 / rate_hz
        self._state_in = self.DeclareVectorInputPort("state_estimate", STATE_SIZE)
        self._control_in = self.DeclareVectorInputPort("control", CONTROL_SIZE)
        # [mode, phase start time, touchdown timer, armed]
        self._discrete = self.DeclareDiscreteState(BasicVector([_IDLE, 0.0, 0.0, 0.0]))
        self._reference = self.DeclareAbstractState(
            AbstractValue.Make(HoverReference([0.0, 0.0, rest_height])))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=self._dt, offset_sec=0.0,
                                                    update=self._update)
        self.DeclareAbstractOutputPort(
            "reference", lambda: AbstractValue.Make(HoverReference([0.0, 0.0, rest_height])),
            self._calc_reference, prerequisites_of_calc={self.abstract_state_ticket(self._reference)})
        self.DeclareVectorOutputPort(
            "vehicle_command", VEHICLE_COMMAND_SIZE,
            lambda c, out: out.SetFromVector(
                [c.get_discrete_state(self._discrete).get_value()[3], 1.0, 0.0]),
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "mode", 1,
            lambda c, out: out.SetFromVector([c.get_discrete_state(self._discrete).get_value()[0]]),
            prerequisites_of_calc={self.xd_ticket()})

    def _calc_reference(self, context, output):
        output.set_value(context.get_abstract_state(0).get_value())

    def _update(self, context, state):
        t = context.get_time()
        d = context.get_discrete_state(self._discrete).get_value().copy()
        mode = int(d[0])
        reference = context.get_abstract_state(0).get_value()
        x = self._state_in.Eval(context)
        new_reference = None
        m = self._mission
        if mode == _IDLE and t < m.takeoff_delay - 1e-9:
            pass                                     # resting, disarmed
        elif mode == _IDLE:
            start = x[0:3].copy()
            yaw = quat_to_yaw(x[6:10])
            goal = start + [0.0, 0.0, m.takeoff_height - start[2]]
            new_reference = line_reference(t, start, goal, m.takeoff_speed, KIND_TAKEOFF, yaw=yaw)
            mode, d[3] = _TAKEOFF, 1.0
        elif mode == _TAKEOFF and t >= reference.t_end:
            new_reference = self._hold(reference, t)
            mode = _HOVER
        elif mode == _HOVER and t >= d[1] + m.hover_time:
            if m.waypoints:
                new_reference = self._waypoints(reference, t)
                mode = _WAYPOINTS
            else:
                new_reference, mode = self._landing(reference, t), _LANDING
        elif mode == _WAYPOINTS and t >= reference.t_end:
            new_reference, mode = self._landing(reference, t), _LANDING
        elif mode == _LANDING:
            u = self._control_in.Eval(context)
            d[2], touched = touchdown_step(d[2], self._dt, x[5], u[0],
                                           x[2] - self._pad_height(), self._touchdown)
            if touched:
                mode, d[3] = _LANDED, 0.0
                new_reference = HoverReference(x[0:3], quat_to_yaw(x[6:10]), t)
        if mode != int(d[0]):
            d[0], d[1] = mode, t
        state.get_mutable_discrete_state(self._discrete).set_value(d)
        if new_reference is not None:
            state.get_mutable_abstract_state(0).set_value(new_reference)

    def _pad_height(self) -> float:
        return float(self._pad_position[2]) if self._mission.land_on == "pad" else 0.0

    @staticmethod
    def _final(reference):
        x, _ = reference.sample(reference.t_end)
        return x[0:3], quat_to_yaw(x[6:10])

    def _hold(self, reference, t):
        p, yaw = self._final(reference)
        return HoverReference(p, yaw, t)

    def _waypoints(self, reference, t):
        p, yaw = self._final(reference)
        points = [p] + [np.asarray(w, dtype=float) for w in self._mission.waypoints]
        durations = [segment_duration(float(np.linalg.norm(b - a)), self._mission.cruise_speed)
                     for a, b in zip(points[:-1], points[1:])]
        return rest_to_rest_reference(t, points, [yaw] * len(points), durations, KIND_SEARCH)

    def _landing(self, reference, t):
        p, yaw = self._final(reference)
        if self._mission.land_on == "pad":
            target, end_yaw = self._pad_position, self._pad_yaw
        else:
            target, end_yaw = np.array([p[0], p[1], 0.0]), yaw
        start = np.zeros((4, 3))
        start[0] = p
        end = landing_end_state(target, self._rest_height, self._planner.end_height_margin,
                                self._planner.v_land)
        distance = float(np.linalg.norm(end[0] - p))
        T = segment_duration(distance, 0.6 * self._mission.cruise_speed, minimum=2.0)
        return boundary_value_reference(t, T, start, end, yaw, end_yaw, KIND_LANDING,
                                        v_land=self._planner.v_land)
