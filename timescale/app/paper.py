"""``timescale paper``: the paper's case end to end - figures, summary table, summary.json.

1. Figure 3: the minimum-time trajectory of the lab robot (nominal model), phase plane and
   torques, re-checked densely.
2. Figure 2: Algorithm 1 on the unfollowable piecewise profile (``paper-fig2``).
3. Figure 4: nominal execution on the plant with 5 % larger masses (``paper-fig4``).
4. Figure 5: Algorithm 2 on the same plant (``paper-fig5``).
5. The sampled experiment (``paper-experiment``), Algorithm 2 and nominal execution.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from ..errors import TimescaleError
from ..progress import Progress
from ..tolerances import END_TOLERANCE_Q

STEPS = ["Figure 3: minimum-time plan", "Figure 2: Algorithm 1", "Figure 4: nominal execution",
         "Figure 5: Algorithm 2", "experiment: Algorithm 2", "experiment: nominal execution",
         "summary"]


def _writable(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".timescale-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise TimescaleError(f"output directory {str(folder)!r} is not writable: "
                             f"{exc.strerror}") from exc


def _row(name: str, result: Any, plan_nominal: float, plan_true: float | None) -> dict:
    m = result.metrics
    return {"scenario": name, "algorithm": result.config.loop.kind,
            "traversal_time": m["traversal_time"], "reached_end": m["reached_end"],
            "reference_arrival_time": m["reference_arrival_time"],
            "plan_time_nominal_model": plan_nominal, "plan_time_true_model": plan_true,
            "max_path_error": m["max_path_error"], "rms_path_error": m["rms_path_error"],
            "max_tracking_error": m["max_tracking_error"],
            "saturation_fraction": m["saturation_fraction"], "min_gamma": m["min_gamma"],
            "end_reason": m["end_reason"], "s_of_max_path_error": m["s_of_max_path_error"]}


def run_paper(out: str | Path = "paper-results", stream=None) -> dict[str, Any]:
    """Reproduce the paper's case into ``out``; return the summary (also ``summary.json``)."""
    folder = Path(out)
    _writable(folder)
    from ..path.paths import load_path
    from ..planning.planner import plan
    from ..robot.load import load_robot
    from ..simulation.run import simulate
    from ..simulation.scenario import load_scenario
    from .plotting import plot_plan, plot_run

    progress = Progress(len(STEPS), "paper", stream=stream)
    t0 = time.perf_counter()
    progress.advance(1, STEPS[0])
    lab, path = load_robot("lab2"), load_path("paper-ellipse")
    nominal = plan(lab, path)
    plot_plan(nominal, folder / "fig3_minimum_time.png",
              title=f"Figure 3: minimum-time trajectory, T = {nominal.traversal_time:.4f} s")
    files = [folder / "fig3_minimum_time.png"]
    runs, rows, true_plans = {}, [], {}
    jobs = [("paper-fig2", None, "fig2_algorithm1.png"),
            ("paper-fig4", None, "fig4_nominal_execution.png"),
            ("paper-fig5", None, "fig5_algorithm2.png"),
            ("paper-experiment", None, "experiment_algorithm2.png"),
            ("paper-experiment", "nominal", "experiment_nominal_execution.png")]
    for (name, algorithm, png), label in zip(jobs, STEPS[1:-1]):
        progress.advance(1, label)
        result = simulate(load_scenario(name), algorithm)
        plot_run(result, folder / png)
        files.append(folder / png)
        key = name if algorithm is None else f"{name}-{algorithm}"
        runs[key] = result
        true_time = None
        if result.plan is not None:  # the true model's own minimum time: the lower bound
            if name not in true_plans:
                true_plans[name] = plan(result.config.plant, result.config.path,
                                        result.plan.constraints.limits).traversal_time
            true_time = true_plans[name]
        rows.append(_row(key, result, result.plan.traversal_time if result.plan else None,
                         true_time))
    progress.advance(1, STEPS[-1])
    fig4, fig5 = runs["paper-fig4"].metrics, runs["paper-fig5"].metrics
    summary = {
        "minimum_time_plan": {"traversal_time": nominal.traversal_time,
                              "max_torque_ratio": nominal.check.max_torque_ratio,
                              "switch_points": [p.as_dict()
                                                for p in nominal.profile.switch_points],
                              "solve_time": nominal.solve_time},
        "scenarios": rows,
        "fig5_vs_fig4_path_error_ratio": fig4["max_path_error"] / fig5["max_path_error"],
        "wall_time": time.perf_counter() - t0,
        "files": [str(f) for f in [*files, folder / "summary.json"]],
    }
    with open(folder / "summary.json", "w") as fh:
        json.dump(summary, fh, indent=2)
    progress.close()
    return summary


def format_table(summary: dict[str, Any]) -> str:
    """The printed summary table."""
    head = (f"{'scenario':<28} {'T run':>7} {'T ref':>7} {'T plan':>7} {'T true':>7} "
            f"{'max path':>9} {'max track':>9} {'saturated':>9}")
    lines = [head, "-" * len(head)]

    def num(v, fmt):
        return f"{'-':>{int(fmt.split('.')[0])}}" if v is None else format(v, fmt)

    for r in summary["scenarios"]:
        lines.append(f"{r['scenario']:<28} {num(r['traversal_time'], '7.3f')} "
                     f"{num(r['reference_arrival_time'], '7.3f')} "
                     f"{num(r['plan_time_nominal_model'], '7.3f')} "
                     f"{num(r['plan_time_true_model'], '7.3f')} {r['max_path_error']:9.4f} "
                     f"{r['max_tracking_error']:9.4f} {r['saturation_fraction']:9.2f}")
    p = summary["minimum_time_plan"]
    lines.append("")
    lines.append(f"minimum-time plan (nominal model): T = {p['traversal_time']:.4f} s, dense "
                 f"max |tau|/tau_max = {p['max_torque_ratio']:.9f}")
    lines.append(f"Algorithm 2 (fig5) max path error is "
                 f"{summary['fig5_vs_fig4_path_error_ratio']:.1f}x smaller than nominal "
                 f"execution's (fig4)")
    lines.append(f"T run: first time s = sf with q within {END_TOLERANCE_Q:g} of f(sf); T ref: "
                 "s = sf alone; T plan / T true: minimum time for the nominal / the true model")
    return "\n".join(lines)
