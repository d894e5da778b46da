"""Campaigns: many randomised runs. `campaign` (what a run is, its randomised draws, success, the
aggregates and tables), `executors` (the local process pool and Ray backends, time-outs, resume)
and `sweep` (grids of scenario overrides).
"""
