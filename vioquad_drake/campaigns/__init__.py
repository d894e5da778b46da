"""Campaigns: many randomised runs. `campaign` (what a run is, its randomised draws, success, the
aggregates and tables), `fault_draws` (a fault per run in a fault campaign), `outcomes` (landed
safely, crash and their rates, per fault kind), `executors` (the local process pool and Ray
backends, time-outs, resume) and `sweep` (grids of scenario overrides).
"""
