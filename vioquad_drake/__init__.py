"""vioquad_drake: vision-based quadcopter landing on Drake.

The package is cut by role (core, config, vehicle, estimation, planning, control, mission,
hardware, outputs, stack, campaigns, bench, commands); `vioquad` (cli.py) is the command line.
The repository's models/, diagrams/ (the scenarios) and tools/ are installed with it as
`vioquad_drake._data` and found through `vioquad_drake.core.paths`.
"""

from importlib.metadata import version

__version__ = version("vioquad_drake")
