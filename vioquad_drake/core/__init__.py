"""Core: what every layer shares, with no Drake systems of its own. Port types and state
layouts (`port_types`: STATE_SIZE, MODES, PadEstimate, VioStatus, PlanRequest, PlanStatus,
Reference), frames and rotations in one place (`rotations`, `state_conversion`), the pinhole camera
model (`camera_model.CameraModel`), the rate model's dynamics (`rate_model`), differential
flatness (`flatness`), references over flat outputs (`references`), the pad's tag layout
(`pad_layout`), where the packaged models and scenarios are (`paths`) and the error types
(`errors`). Pure functions, testable without a Context.
"""
