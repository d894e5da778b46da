"""Outputs: what a run leaves behind. The logged signals (`flight_log.FlightLog`,
`ReferenceSampler`, `PadEstimateSampler`), summary.json (`metrics.compute_summary`), the files of a
run (`run_outputs.write_outputs`), figures (`flight_plots`, `thesis_figures`), the Meshcat overlay
and camera frustum (`MeshcatOverlay`, `CameraFrustum`) and the EuRoC recorder (`EurocRecorder`).
"""
