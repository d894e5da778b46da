"""Writing a run's outputs: summary.json, log.npz, flight.png, scenario.yaml, the replay."""

import json
from pathlib import Path

from vioquad_drake.outputs.metrics import compute_summary
from vioquad_drake.outputs.flight_plots import plot_flight
from vioquad_drake.config.scenario import dump_scenario
from vioquad_drake.outputs.thesis_figures import write_figures as write_thesis_figures


def run_extras(built) -> dict:
    """Figures the components measured themselves (solve times, plan counts, ...)."""
    extra = {}
    controller = built.systems.get("controller")
    if controller is not None and hasattr(controller, "step_times"):
        extra["controller_step_s"] = list(controller.step_times)
    for system in built.systems.values():
        report = getattr(system, "summary_fields", None)
        if callable(report):
            extra.update(report())
    return extra


def write_outputs(built, context, scenario, out: Path, wall_time_s: float, html=None,
                  meshcat=None) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    extra = run_extras(built)
    arrays = built.log.save_npz(context, out / "log.npz",
                                extra={"controller_step_s": extra.get("controller_step_s", [])})
    summary = compute_summary(arrays, scenario, built.down_camera, wall_time_s, extra)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "scenario.yaml").write_text(dump_scenario(scenario))
    plot_flight(arrays, out / "flight.png", title=scenario.name)
    # Figures 5.4 and 5.5 of the thesis, for runs with a landing phase on the pad.
    write_thesis_figures(arrays, built.down_camera, scenario, out)
    for system in built.systems.values():
        writer = getattr(system, "write_figures", None)
        if callable(writer):
            writer(arrays, out)
    if html is not None and meshcat is not None:
        Path(html).parent.mkdir(parents=True, exist_ok=True)
        Path(html).write_text(meshcat.StaticHtml())
    return summary
