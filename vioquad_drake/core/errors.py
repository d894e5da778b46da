"""The package's errors: one base, a type per cause, each message one line naming what was wrong.

`vioquad` prints any of them as `error: ...`: a `ScenarioError` (config.loader: the scenario or
the command line is wrong) exits with 2, like argparse's usage errors; the others are failures
of a run whose input was valid and exit with 1.
"""


class VioquadError(Exception):
    """Base of the errors raised for a run that cannot go on."""


class LinkError(VioquadError):
    """The MAVLink link or the autopilot behind it: no heartbeat, no telemetry, a clock out of
    lockstep, a command refused, a vehicle in a state the run cannot start from."""


class DeviceError(VioquadError):
    """A sensor device (a camera, the RealSense) that cannot be opened or started."""


class SolverError(VioquadError, RuntimeError):
    """A solver that is missing or failed where nothing falls back."""


class DatasetError(VioquadError, ValueError):
    """Recorded data (a EuRoC folder) that cannot be read; the message names the file."""


class MissingDependencyError(VioquadError):
    """An optional package that what was asked for needs (pyserial, pyrealsense2, Ray, OpenCV
    with GStreamer) is not installed; the message says how to install it."""
