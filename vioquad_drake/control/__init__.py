"""Control: commands [tau, omega_B] for the rate loop. `Pampc` (perception-aware MPC, thesis
(4.20)-(4.21), also the plain MPC) by real-time iteration (`pampc_rti.RtiSolver` on OSQP) over the
vectorised NLP (`pampc_problem`), with `pampc_reference_nlp` solving the same NLP to convergence
for comparison; `GeometricController` (SE(3) tracking, the take-off baseline).
"""
