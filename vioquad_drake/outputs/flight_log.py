"""What a run records: vector logs of the diagram's signals, written to `log.npz`.

Signals are logged by Drake `VectorLogSink`s at the scenario's `visualization.log_hz`, and the
true state once more at the down camera's frame times, for the image-plane metrics.
"""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from vioquad_drake.core.port_types import MODES, REFERENCE_KINDS, VIO_HEALTH_COLUMNS, kind_code
from vioquad_drake.core.references import HoverReference

REFERENCE_SAMPLE_SIZE = 15   # [kind code, x_d (10), u_d (4)]


class ReferenceSampler(LeafSystem):
    """The abstract `reference` sampled at the current time, as a vector for logging."""

    def __init__(self):
        super().__init__()
        self.DeclareAbstractInputPort("reference", AbstractValue.Make(HoverReference([0, 0, 0])))
        self.DeclareVectorOutputPort("reference_sample", REFERENCE_SAMPLE_SIZE, self._calc)

    def _calc(self, context, output):
        reference = self.get_input_port(0).Eval(context)
        x, u = reference.sample(context.get_time())
        output.SetFromVector(np.concatenate([[kind_code(reference.kind)], x, u]))


PAD_ESTIMATE_COLUMNS = ["x", "y", "z", "yaw", "vx", "vy", "vz", "visible", "valid", "t_last"]


class PadEstimateSampler(LeafSystem):
    """The abstract `pad_estimate` as a vector for logging (NaN until valid)."""

    def __init__(self):
        super().__init__()
        from vioquad_drake.core.port_types import PadEstimate
        self.DeclareAbstractInputPort("pad_estimate", AbstractValue.Make(PadEstimate()))
        self.DeclareVectorOutputPort("pad_estimate_sample", len(PAD_ESTIMATE_COLUMNS), self._calc)

    def _calc(self, context, output):
        pad = self.get_input_port(0).Eval(context)
        if not pad.valid:
            output.SetFromVector(np.concatenate([np.full(7, np.nan), [0.0, 0.0, np.nan]]))
            return
        output.SetFromVector(np.concatenate([pad.X_WA.translation(), [pad.yaw()], pad.v_W,
                                             [float(pad.visible), 1.0, pad.t_last]]))


@dataclasses.dataclass
class FlightLog:
    sinks: dict            # name -> VectorLogSink
    channel_names: dict    # name -> column names

    @classmethod
    def add_to(cls, builder, ports: dict, period: float, frame_period: float | None,
               true_state_port=None) -> "FlightLog":
        """`ports`: name -> output port to log at `period`."""
        sinks = {name: LogVectorOutput(port, builder, period) for name, port in ports.items()}
        if frame_period is not None and true_state_port is not None:
            sinks["true_state_at_frames"] = LogVectorOutput(true_state_port, builder, frame_period)
        for name, sink in sinks.items():
            sink.set_name(f"log_{name}")
        names = {
            "true_state": STATE_NAMES, "state_estimate": STATE_NAMES,
            "true_state_at_frames": STATE_NAMES, "true_pad_state": STATE_NAMES,
            "control": ["tau", "wx", "wy", "wz"],
            "reference": ["kind"] + STATE_NAMES[:10] + ["tau", "wx", "wy", "wz"],
            "mode": ["mode"], "gear_contact": ["contact"],
            "rotor_thrusts": ["f1", "f2", "f3", "f4"],
            "pad_estimate": PAD_ESTIMATE_COLUMNS, "vio_estimate": STATE_NAMES,
            "vio_health": VIO_HEALTH_COLUMNS, "state_source": ["source"],
            "fallback_attitude": ["qw", "qx", "qy", "qz", "wx", "wy", "wz"],
            "fallback_vertical": ["z", "vz", "valid"],
        }
        return cls(sinks=sinks, channel_names={k: names.get(k, []) for k in sinks})

    def arrays(self, root_context) -> dict:
        """name -> (times (n,), data (n, k)); repeated samples at one time keep the last."""
        out = {}
        for name, sink in self.sinks.items():
            log = sink.FindLog(root_context)
            t, data = log.sample_times().copy(), log.data().T.copy()
            if len(t):
                keep = np.append(np.diff(t) > 0, True)
                t, data = t[keep], data[keep]
            out[name] = (t, data)
        return out

    def save_npz(self, root_context, path, extra: dict | None = None) -> dict:
        arrays = self.arrays(root_context)
        flat = {}
        for name, (t, data) in arrays.items():
            flat[f"{name}_t"] = t
            flat[name] = data
            flat[f"{name}_columns"] = np.array(self.channel_names.get(name, []))
        flat["mode_names"] = np.array(MODES)
        flat["reference_kinds"] = np.array(REFERENCE_KINDS)
        for key, value in (extra or {}).items():
            flat[key] = np.asarray(value)
        np.savez_compressed(path, **flat)
        return arrays


STATE_NAMES = ["x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "wx", "wy", "wz"]
