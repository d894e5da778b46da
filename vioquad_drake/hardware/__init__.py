"""Hardware: the real vehicle behind SimVehicle's ports. `HardwareVehicle` (MavlinkVehicle plus a
render-only world) over `MavlinkVehicle` (PX4 offboard over MAVLink: `mavlink_link.MavlinkLink`,
the pure `offboard_policy.policy_step`, PX4's modes in `px4_modes`, ENU/FLU <-> NED/FRD in
`frames_ned`, the thrust map in `thrust_map`), camera drivers (`camera_drivers`: V4L2/GStreamer
through OpenCV, `RealSenseD435i`) and Kalibr calibration (`kalibr`).
"""
