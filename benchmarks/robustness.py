"""Robustness table: path error and traversal time under model error, for nominal
execution, Algorithm 1 and Algorithm 2.

Run:  python benchmarks/robustness.py [--markdown]

* lab2 along the paper's ellipse (paper gains, the paper-fig5 loop constants and
  conflict rule), true masses -20 % .. +50 % of the model;
* ur5 along ur5-demo (README gains, ``execute`` defaults), an unmodelled payload of
  0 .. 8 kg at 5 cm from the flange.

Each cell: max path error (rad) / reference arrival time (s), or how the run ended
if the reference never arrived.  A second table: the exact model, Algorithm 2 on a
plan at 100 % and at 99.5 % of the torque limits (the scaler keeps the full limits):
arrival against the full-limit plan's time / max path error.  In the first, the last
column is the true plant's own minimum time on the path (the physical limit).  The
lab2 rows run one parametric closed loop for every plant
(``LoopConfig(parametric_plant=True)``: the plant is data); the ur5 rows go through
``execute()``, one library per plant.
"""

from __future__ import annotations

import argparse
import dataclasses

from timescale import execute, load_path, load_robot, plan
from timescale.planning.constraints import Limits
from timescale.simulation.run import run_config
from timescale.simulation.scenario import build, load_scenario

ALGORITHMS = ("nominal", "alg1", "alg2")


def _cell(m: dict) -> str:
    arrival = m["reference_arrival_time"]
    if arrival is None:
        return f"{m['max_path_error']:.3g} / {m['end_reason'].split(':')[0].split(' (')[0]}"
    return f"{m['max_path_error']:.3g} / {arrival:.3f}"


def lab2_rows() -> list[list[str]]:
    cfg, nominal = build(load_scenario("paper-fig5"))
    rows = []
    for e in (-0.20, -0.10, 0.0, 0.05, 0.10, 0.20, 0.50):
        plant = cfg.model.with_scaled_inertia(1 + e)
        cells = []
        for kind in ALGORITHMS:
            run = dataclasses.replace(cfg, plant=plant, parametric_plant=True,
                                      loop=dataclasses.replace(cfg.loop, kind=kind),
                                      name=f"robust_lab2_{kind}")
            cells.append(_cell(run_config(run, 12.0)[1]))
        true_min = plan(plant, cfg.path).traversal_time
        rows.append([f"lab2, mass {e:+.0%}", *cells, f"{true_min:.3f}"])
    return rows


def ur5_rows() -> list[list[str]]:
    robot = load_robot("ur5", damping=0.5)
    path = load_path("ur5-demo")
    nominal = plan(robot, path)
    rows = []
    for mass in (0.0, 1.0, 3.0, 5.0, 8.0):
        plant = robot.with_payload(mass, com=[0, 0.05, 0]) if mass else robot
        cells = [_cell(execute(nominal, plant, algorithm=kind, kp=2500, kv=100).metrics)
                 for kind in ALGORITHMS]
        rows.append([f"ur5, payload {mass:g} kg", *cells,
                     f"{plan(plant, path).traversal_time:.3f}"])
    return rows


def headroom_rows() -> list[list[str]]:
    """The exact model, Algorithm 2 (``execute`` defaults, the full torque limits on-line)
    on a plan at 100 % and at 99.5 % of the torque limits: arrival against the full-limit
    plan's time, and max path error."""
    cases = (("lab2", {}, "paper-ellipse", 81.0, 18.0),
             ("ur5", {"damping": 0.5}, "ur5-demo", 2500.0, 100.0),
             ("panda", {}, "panda-demo", 2500.0, 100.0))
    rows = []
    for name, options, path_name, kp, kv in cases:
        robot, path = load_robot(name, **options), load_path(path_name)
        full = plan(robot, path)
        cells = [name, f"{full.traversal_time:.4f}"]
        for scale in (1.0, 0.995):
            p = full if scale == 1.0 else plan(robot, path, Limits(torque_scale=scale))
            m = execute(p, robot, algorithm="alg2", kp=kp, kv=kv).metrics
            ratio = m["reference_arrival_time"] / full.traversal_time - 1
            cells.append(f"{ratio * 100:+.3f} % / {m['max_path_error']:.2g}")
        rows.append(cells)
    return rows


def _table(head: list[str], rows: list[list[str]]) -> None:
    print("| " + " | ".join(head) + " |")
    print("|" + "|".join("---" for _ in head) + "|")
    for r in rows:
        print("| " + " | ".join(r) + " |")


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    _table(["plant", "nominal", "Algorithm 1", "Algorithm 2", "true min. time"],
           lab2_rows() + ur5_rows())
    print()
    _table(["robot (exact model)", "minimum time (s)", "Algorithm 2, plan at 100 %",
            "Algorithm 2, plan at 99.5 %"], headroom_rows())


if __name__ == "__main__":
    main()
