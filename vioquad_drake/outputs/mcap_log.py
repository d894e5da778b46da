"""`McapLog`: a run as an MCAP file for Foxglove (`vioquad sim --mcap FILE`), written by the
foxglove SDK while the simulation runs (publish events only: it never changes the run).

Topics (messages in mcap_messages.py, frames there too); every stamp is the simulation's clock
(sim_clock.stamp_ns: SIM_EPOCH_NS + t in ns, as the EuRoC export's), header and log time alike:
- `/tf` (foxglove.FrameTransforms), every `period`: world->body, world->pad, body->each camera,
  world->body_estimate, world->pad_estimate (once valid);
- `/down_camera/image`, `/stereo_left/image`, `/stereo_right/image` (foxglove.CompressedImage,
  JPEG; colour, or grey for the cameras in `grey`) at every `image_decimation[camera]`-th
  capture, stamped at the capture, each with `/<camera>/calibration` (CameraCalibration);
- `/down_camera/tags` (foxglove.ImageAnnotations): each frame the pad estimator processed,
  every decoded tag's outline and id, stamped at the capture;
- `/scene/plan`, `/scene/horizon`, `/scene/pad_estimate` (foxglove.SceneUpdate): each new
  reference's path, each new MPC horizon, each new pad fit;
- `/log` (foxglove.Log): mode changes, new references, plan results, the pad found, VIO
  initialised / reset / health, touchdown and lift-off;
- JSON (schemas `vioquad.*`), every `period`: `/state/true`, `/state/estimate` (State),
  `/control`, `/reference`, `/rotor_thrusts`, `/contact`, `/pad/estimate` (with its error to
  the true pad), `/vio/status`; `/mode` at each change.

The file is opened when the diagram initialises and closed by `finish()` (after the run; it
adds the run's summary and scenario as MCAP metadata). What has been written (the last mode,
plan, capture, ...) is the writer's own bookkeeping, kept in this object like the Meshcat
overlay's and the EuRoC recorder's: it decides nothing the diagram does, so it is not state.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from vioquad_drake.core.port_types import (MODES, REFERENCE_KINDS, STATE_SIZE, PadEstimate,
                                           PlanStatus, VioStatus)
from vioquad_drake.core.references import HoverReference
from vioquad_drake.core.rotations import quat_to_yaw
from vioquad_drake.estimation.pad.landing_pad_estimator import TagDetections
from vioquad_drake.outputs import mcap_messages as msg
from vioquad_drake.outputs.flight_log import REFERENCE_SAMPLE_SIZE
from vioquad_drake.outputs.sim_clock import stamp_ns

VECTOR_INPUTS = {"true_state": STATE_SIZE, "true_pad_state": STATE_SIZE, "control": 4,
                 "mode": 1, "reference_sample": REFERENCE_SAMPLE_SIZE,
                 "state_estimate": STATE_SIZE, "rotor_thrusts": 4, "gear_contact": 1}
ABSTRACT_INPUTS = {"reference": lambda: HoverReference([0.0, 0.0, 0.0]),
                   "pad_estimate": PadEstimate, "vio_status": VioStatus,
                   "tag_detections": TagDetections, "plan_status": PlanStatus}
# `reference` (abstract): its path when a new one comes; `reference_sample`: flight_log's
# ReferenceSampler output, the reference at the current time (sampled once for both logs)
REQUIRED = ("true_state", "true_pad_state", "control", "mode", "reference", "reference_sample")
JSON_TOPICS = {"/state/true": "vioquad.State", "/state/estimate": "vioquad.State",
               "/control": "vioquad.Control", "/reference": "vioquad.Reference",
               "/rotor_thrusts": "vioquad.RotorThrusts", "/contact": "vioquad.Contact",
               "/mode": "vioquad.Mode", "/pad/estimate": "vioquad.PadEstimate",
               "/vio/status": "vioquad.VioStatus"}
PLAN_SAMPLES = 200


class McapLog(LeafSystem):
    """See the module docstring. `inputs`: the optional input ports to declare (names of
    VECTOR_INPUTS and ABSTRACT_INPUTS) besides REQUIRED; `cameras`: CameraModel by port prefix
    (`down`, `stereo_left`, `stereo_right`), each with inputs `<prefix>_image` and
    `<prefix>_image_time`; `horizon_size`: points of the `horizon` input (0: none);
    `image_decimation`: every how many captures an image is kept, by prefix (default 1)."""

    def __init__(self, path, period: float, inputs=(), cameras: dict | None = None,
                 horizon_size: int = 0, pad_ids=(), pad_size: float = 1.0,
                 image_decimation: dict | None = None, grey=(), jpeg_quality: int = 70):
        super().__init__()
        self.path = Path(path)
        self._decimation = {k: int(v) for k, v in (image_decimation or {}).items()}
        self._grey, self._quality = frozenset(grey), int(jpeg_quality)
        self._pad_ids, self._pad_size = frozenset(int(i) for i in pad_ids), float(pad_size)
        self._ports = {}
        for name in REQUIRED + tuple(inputs):
            if name in VECTOR_INPUTS:
                self._ports[name] = self.DeclareVectorInputPort(name, VECTOR_INPUTS[name])
            elif name in ABSTRACT_INPUTS:
                self._ports[name] = self.DeclareAbstractInputPort(
                    name, AbstractValue.Make(ABSTRACT_INPUTS[name]()))
            else:
                raise ValueError(f"McapLog: no input '{name}' (known: "
                                 f"{sorted(VECTOR_INPUTS) + sorted(ABSTRACT_INPUTS)})")
        self._horizon = (self.DeclareVectorInputPort("horizon", 3 * horizon_size)
                         if horizon_size else None)
        self._cameras = {}
        for prefix, model in (cameras or {}).items():
            k = model.intrinsics
            image = self.DeclareAbstractInputPort(
                f"{prefix}_image", AbstractValue.Make(ImageRgba8U(k.width, k.height)))
            time = self.DeclareVectorInputPort(f"{prefix}_image_time", 1)
            self._cameras[prefix] = (image, time, model, msg.rigid_transform_pq(model.X_BC))
        self.DeclareInitializationPublishEvent(self._open)
        self.DeclarePeriodicPublishEvent(period_sec=period, offset_sec=0.0, publish=self._publish)
        self._writer = None

    @staticmethod
    def frame_of(prefix: str) -> str:
        return "down_camera" if prefix == "down" else prefix

    # -- the file ------------------------------------------------------------------------------

    def _open(self, context):
        import foxglove
        from foxglove import channels
        self.finish()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._context = foxglove.Context()
        self._writer = foxglove.open_mcap(self.path, allow_overwrite=True, context=self._context)
        c = self._context
        self._ch = {"/tf": channels.FrameTransformsChannel("/tf", context=c),
                    "/scene/plan": channels.SceneUpdateChannel("/scene/plan", context=c),
                    "/log": channels.LogChannel("/log", context=c)}
        if self._horizon is not None:
            self._ch["/scene/horizon"] = channels.SceneUpdateChannel("/scene/horizon", context=c)
        if "pad_estimate" in self._ports:
            self._ch["/scene/pad_estimate"] = channels.SceneUpdateChannel("/scene/pad_estimate",
                                                                          context=c)
        if "tag_detections" in self._ports:
            self._ch["/down_camera/tags"] = channels.ImageAnnotationsChannel("/down_camera/tags",
                                                                             context=c)
        for prefix in self._cameras:
            frame = self.frame_of(prefix)
            self._ch[f"/{frame}/image"] = channels.CompressedImageChannel(f"/{frame}/image",
                                                                         context=c)
            self._ch[f"/{frame}/calibration"] = channels.CameraCalibrationChannel(
                f"/{frame}/calibration", context=c)
        needs = {"/state/estimate": "state_estimate", "/rotor_thrusts": "rotor_thrusts",
                 "/contact": "gear_contact", "/pad/estimate": "pad_estimate",
                 "/vio/status": "vio_status"}
        for topic, schema in JSON_TOPICS.items():
            if topic not in needs or needs[topic] in self._ports:
                self._ch[topic] = foxglove.Channel(topic, message_encoding="json",
                                                   schema=msg.json_schema(schema), context=c)
        self._last = {"mode": None, "reference": None, "horizon": None, "pad_t": None,
                      "tags_t": -np.inf, "plan_seq": 0, "vio": None, "contact": None,
                      "pad_found": False}
        self._last_capture = {prefix: -np.inf for prefix in self._cameras}
        self._frames = {prefix: 0 for prefix in self._cameras}

    def _log(self, topic: str, message, ns: int):
        self._ch[topic].log(message, log_time=int(ns))

    def _event(self, ns: int, text: str, level: str = "info"):
        self._log("/log", msg.log_message(ns, text, level), ns)

    def finish(self, summary: dict | None = None, scenario_text: str | None = None):
        """Close the file (idempotent), with the run's summary and scenario as metadata."""
        if self._writer is None:
            return
        if summary is not None:
            self._writer.write_metadata("summary", {k: json.dumps(v) for k, v in summary.items()})
        if scenario_text is not None:
            self._writer.write_metadata("scenario", {"yaml": scenario_text})
        self._writer.close()
        self._writer = None

    # -- each publish --------------------------------------------------------------------------

    def _value(self, name, context):
        port = self._ports.get(name)
        return None if port is None or not port.HasValue(context) else port.Eval(context)

    def _publish(self, context):
        if self._writer is None:
            self._open(context)
        t = context.get_time()
        ns = stamp_ns(t)
        x = self._ports["true_state"].Eval(context)
        pad = self._ports["true_pad_state"].Eval(context)
        frames = [msg.transform(ns, "world", "body", x[0:3], x[6:10]),
                  msg.transform(ns, "world", "pad", pad[0:3], pad[6:10])]
        for prefix, (_, _, _, X_BC) in self._cameras.items():
            frames.append(msg.transform(ns, "body", self.frame_of(prefix), *X_BC))
        self._log("/state/true", msg.state_fields(x), ns)
        estimate = self._value("state_estimate", context)
        if estimate is not None and np.all(np.isfinite(estimate)):
            frames.append(msg.transform(ns, "world", "body_estimate", estimate[0:3],
                                        estimate[6:10]))
            self._log("/state/estimate", msg.state_fields(estimate), ns)
        frames += self._pad_estimate(context, ns, pad)
        self._log("/tf", msg.transforms(frames), ns)
        self._signals(context, ns)
        self._events(context, ns)
        self._scene(context, t, ns)
        self._images(context)
        self._tags(context)

    def _pad_estimate(self, context, ns, pad) -> list:
        est = self._value("pad_estimate", context)
        if est is None or not est.valid:
            return []
        p, q = msg.rigid_transform_pq(est.X_WA)
        if not self._last["pad_found"]:
            self._last["pad_found"] = True
            self._event(ns, "pad found at ({:.2f}, {:.2f}, {:.2f}) m".format(*p))
        if est.t_last != self._last["pad_t"]:
            self._last["pad_t"] = est.t_last
            self._log("/scene/pad_estimate", msg.pad_entity(ns, p, q, self._pad_size), ns)
        v = est.v_W
        self._log("/pad/estimate", dict(
            x=float(p[0]), y=float(p[1]), z=float(p[2]), yaw=float(est.yaw()), vx=float(v[0]),
            vy=float(v[1]), vz=float(v[2]), t_last=float(est.t_last), visible=bool(est.visible),
            error_m=float(np.linalg.norm(np.asarray(p) - pad[0:3]))), ns)
        return [msg.transform(ns, "world", "pad_estimate", p, q)]

    def _signals(self, context, ns):
        u = self._ports["control"].Eval(context)
        self._log("/control", dict(zip(("tau", "wx", "wy", "wz"), map(float, u))), ns)
        r = self._ports["reference_sample"].Eval(context)
        xd, ud = r[1:11], r[11:15]
        self._log("/reference", dict(
            kind=REFERENCE_KINDS[int(r[0])],
            **dict(zip(("x", "y", "z", "vx", "vy", "vz"), map(float, xd[0:6]))),
            yaw=float(quat_to_yaw(xd[6:10])),
            **dict(zip(("tau", "wx", "wy", "wz"), map(float, ud)))), ns)
        thrusts = self._value("rotor_thrusts", context)
        if thrusts is not None:
            self._log("/rotor_thrusts", dict(zip(("f1", "f2", "f3", "f4"), map(float, thrusts))),
                      ns)
        contact = self._value("gear_contact", context)
        if contact is not None:
            self._log("/contact", {"contact": float(contact[0])}, ns)
            touching = bool(contact[0] > 0.5)
            idle = self._last["mode"] in (None, MODES.index("idle"))   # settling on the gear
            if not idle and self._last["contact"] not in (None, touching):
                self._event(ns, "touchdown" if touching else "lift-off")
            self._last["contact"] = touching
        vio = self._value("vio_status", context)
        if vio is not None:
            self._log("/vio/status", dict(
                initialised=bool(vio.initialised), healthy=bool(vio.healthy),
                tracked_features=int(vio.tracked_features), keyframes=int(vio.keyframes),
                resets=int(vio.resets), landmarks=int(vio.landmarks),
                last_update_ms=float(vio.last_update_ms),
                consistency_chi2=float(vio.consistency_chi2), bias_jumps=int(vio.bias_jumps),
                bias_adapting=bool(vio.bias_adapting), health_reason=str(vio.health_reason)), ns)

    def _events(self, context, ns):
        mode = int(self._ports["mode"].Eval(context)[0])
        if mode != self._last["mode"]:
            before = MODES[self._last["mode"]] if self._last["mode"] is not None else None
            self._last["mode"] = mode
            self._log("/mode", {"code": mode, "mode": MODES[mode]}, ns)
            self._event(ns, f"mode {MODES[mode]}" + (f" (was {before})" if before else ""))
        status = self._value("plan_status", context)
        if status is not None and status.seq != self._last["plan_seq"]:
            self._last["plan_seq"] = status.seq
            ok = status.success and status.feasible
            self._event(ns, f"plan {status.seq} ({status.kind}): {status.message}; "
                        f"{status.solve_ms:.1f} ms, {status.duration:.2f} s long",
                        "info" if ok else "warning")
        vio = self._value("vio_status", context)
        if vio is not None:
            now = (bool(vio.initialised), bool(vio.healthy), int(vio.resets))
            was = self._last["vio"]
            if was is not None and now != was:
                if now[0] and not was[0]:
                    self._event(ns, "VIO initialised")
                if now[2] > was[2]:
                    self._event(ns, f"VIO reset ({now[2]} so far)", "warning")
                if now[1] != was[1] and now[0]:
                    self._event(ns, "VIO healthy" if now[1] else "VIO unhealthy",
                                "info" if now[1] else "warning")
            self._last["vio"] = now

    def _scene(self, context, t, ns):
        reference = self._ports["reference"].Eval(context)
        if reference.uid != self._last["reference"]:
            self._last["reference"] = reference.uid
            t_end = max(reference.t_end, t + 1e-3)
            times = np.linspace(max(reference.t0, t), t_end, PLAN_SAMPLES)
            points = reference.sample_many(times)[0][:, 0:3]
            text = f"{reference.kind} from {reference.t0:.2f} s to {reference.t_end:.2f} s"
            self._log("/scene/plan", msg.line_entity(
                ns, "plan", points, msg.KIND_RGBA.get(reference.kind, (1, 1, 1, 1)), 0.03, text),
                ns)
            self._event(ns, f"reference: {text}")
        if self._horizon is not None:
            points = self._horizon.Eval(context).reshape(-1, 3)
            finite = points[np.all(np.isfinite(points), axis=1)]
            solved = np.any(finite != 0.0)            # before the first solve: all zero
            if len(finite) >= 2 and solved and (self._last["horizon"] is None
                                     or not np.array_equal(finite, self._last["horizon"])):
                self._last["horizon"] = finite.copy()
                self._log("/scene/horizon", msg.line_entity(ns, "horizon", finite,
                                                            msg.HORIZON_RGBA, 0.02), ns)

    def _images(self, context):
        for prefix, (image_port, time_port, model, _) in self._cameras.items():
            capture = float(time_port.Eval(context)[0])
            if capture < 0 or capture <= self._last_capture[prefix]:
                continue
            self._last_capture[prefix] = capture
            n = self._frames[prefix]
            self._frames[prefix] += 1
            if n % self._decimation.get(prefix, 1):
                continue
            image = image_port.Eval(context)
            if image.width() == 0:
                continue
            code = cv2.COLOR_RGBA2GRAY if prefix in self._grey else cv2.COLOR_RGBA2BGR
            ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(image.data, code),
                                    [cv2.IMWRITE_JPEG_QUALITY, self._quality])
            if not ok:
                raise RuntimeError(f"McapLog: JPEG encoding of the {prefix} image failed")
            ns, frame = stamp_ns(capture), self.frame_of(prefix)
            self._log(f"/{frame}/image", msg.jpeg_image(ns, frame, jpeg.tobytes()), ns)
            self._log(f"/{frame}/calibration", msg.calibration(ns, frame, model.intrinsics), ns)

    def _tags(self, context):
        tags = self._value("tag_detections", context)
        if tags is None or tags.capture_time < 0 or tags.capture_time <= self._last["tags_t"]:
            return
        self._last["tags_t"] = tags.capture_time
        ns = stamp_ns(tags.capture_time)
        self._log("/down_camera/tags", msg.tag_annotations(ns, tags.detections, self._pad_ids),
                  ns)
