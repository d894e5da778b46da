"""Planning: minimum-snap trajectories. `FovMinSnapPlanner` (the LeafSystem: `request`,
`state_estimate`, `pad_estimate` in; `reference`, `plan_status` out) over `landing_planner.plan_landing`
(the FOV-constrained landing QP, thesis (4.10)-(4.16)), `search_trajectory.plan_search` (the
lawnmower), the piecewise-polynomial QP machinery (`min_snap`) and its exact least-distance solver
(`least_distance`; OSQP selectable), the FOV methods (`certified_fov` and `fov_certificate`: the
inscribed cone; `certified_image` and `pyramid_certificate`: the image rectangle; `sampled_fov`),
the exact projection check (`fov_constraints`), flyability (`flyability`) and the landing duration
(`time_allocation`).
"""
