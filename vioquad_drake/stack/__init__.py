"""Stack: the whole diagram and the operations over it. `build.build_diagram(scenario)` assembles
one sequence of `add_*` calls (vehicle, estimator, mission from `missions`, controller, logs,
Meshcat) and returns a `BuiltDiagram`; `simulate.simulate` runs it with Drake's Simulator and
writes the outputs; `fly.fly` flies it against PX4 over MAVLink in real time or SITL lockstep.
"""
