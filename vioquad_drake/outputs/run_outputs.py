"""Writing a run's outputs: summary.json, log.npz, flight.png, scenario.yaml, the replay.

Systems add their own parts through two optional hooks, called with the final root Context
of the run (each system finds its own with `GetMyContextFromRoot`):
- `summary_fields(root_context) -> dict`: figures for summary.json (metrics.compute_summary
  takes the keys it knows);
- `write_figures(root_context, arrays, out)`: files of their own in `out`.
What a system decided comes from the Context; wall times and reports from the `diagnostics`
logger (core.diagnostics) the system records into.
"""

import json
from pathlib import Path

from vioquad_drake.outputs.metrics import compute_summary
from vioquad_drake.outputs.flight_plots import plot_flight
from vioquad_drake.config.scenario import dump_scenario
from vioquad_drake.outputs.thesis_figures import write_figures as write_thesis_figures
from vioquad_drake.outputs.vio_trajectory import write_vio_trajectories


def run_extras(built, context) -> dict:
    """Figures the components measured themselves (solve times, plan counts, ...), from the
    final root `context` and the systems' diagnostics."""
    extra = {}
    controller = built.systems.get("controller")
    diagnostics = getattr(controller, "diagnostics", None)
    if diagnostics is not None:
        extra["controller_step_s"] = diagnostics.values(controller, "step_s")
    for system in built.systems.values():
        report = getattr(system, "summary_fields", None)
        if callable(report):
            extra.update(report(context))
    return extra


def write_outputs(built, context, scenario, out: Path, wall_time_s: float, html=None,
                  meshcat=None) -> dict:
    """`context`: the run's final root Context."""
    out.mkdir(parents=True, exist_ok=True)
    extra = run_extras(built, context)
    arrays = built.log.save_npz(context, out / "log.npz",
                                extra={"controller_step_s": extra.get("controller_step_s", [])})
    extra.update(write_vio_trajectories(built, context, arrays, out))   # groundtruth.tum
    summary = compute_summary(arrays, scenario, built.down_camera, wall_time_s, extra)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "scenario.yaml").write_text(dump_scenario(scenario))
    plot_flight(arrays, out / "flight.png", title=scenario.name)
    # Figures 5.4 and 5.5 of the thesis, for runs with a landing phase on the pad.
    write_thesis_figures(arrays, built.down_camera, scenario, out)
    for system in built.systems.values():
        writer = getattr(system, "write_figures", None)
        if callable(writer):
            writer(context, arrays, out)
    if html is not None and meshcat is not None:
        Path(html).parent.mkdir(parents=True, exist_ok=True)
        Path(html).write_text(meshcat.StaticHtml())
    return summary
