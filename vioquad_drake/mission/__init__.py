"""Mission: what the vehicle is asked to do. `LandingSupervisor` (the search-and-land flow of
Figure 4.2 over the pure `supervisor_logic.supervisor_step`), `ScriptedMission` (take off,
hover, land, no perception), `StateSourceSwitch` (which estimate the stack flies on: VIO, the
pad-relative fix or IMU dead reckoning), `DescentOverride` (the blind descent of the fallback)
and touchdown detection (`touchdown`).
"""
