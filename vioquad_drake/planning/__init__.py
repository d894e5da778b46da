"""Planning: minimum-snap trajectories. `FovMinSnapPlanner` (the LeafSystem: `request`,
`state_estimate`, `pad_estimate` in; `reference`, `plan_status` out) over `landing_planner.plan_landing`
(the FOV-constrained landing QP, thesis (4.10)-(4.16)), `search_trajectory.plan_search` (the
lawnmower), the piecewise-polynomial QP machinery on OSQP (`min_snap`), the field-of-view rows and
the exact projection check (`fov_constraints`) and the landing duration (`time_allocation`).
"""
