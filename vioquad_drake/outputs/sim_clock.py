"""The clock of the files other tools read (the EuRoC export, the MCAP log): simulation time t
as integer nanoseconds from a fixed epoch, SIM_EPOCH_NS + round(t * 1e9).

The epoch is 2023-11-14 22:13:20 UTC (1.7e18 ns after the Unix epoch): every stamp has 19
digits, like the real EuRoC sequences', so file names made of stamps sort in time order, and
tools that read stamps as Unix time show a plausible date. Only differences of stamps mean
anything; t = 0 is the start of the simulation.
"""

SIM_EPOCH_NS = 1_700_000_000_000_000_000


def stamp_ns(t: float) -> int:
    """The stamp of simulation time `t` (s)."""
    return SIM_EPOCH_NS + int(round(float(t) * 1e9))


def sim_time(stamp: int) -> float:
    """Simulation time (s) of a stamp."""
    return (int(stamp) - SIM_EPOCH_NS) * 1e-9
