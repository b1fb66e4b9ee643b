"""Robustness table: path error and traversal time under model error, for nominal
execution, Algorithm 1 and Algorithm 2.

Run:  python benchmarks/robustness.py [--markdown]

* lab2 along the paper's ellipse (paper gains, the paper-fig5 loop constants and
  conflict rule), true masses -20 % .. +50 % of the model;
* ur5 along ur5-demo (README gains, ``execute`` defaults), an unmodelled payload of
  0 .. 8 kg at 5 cm from the flange.

Each cell: max path error (rad) / reference arrival time (s), or how the run ended
if the reference never arrived.  The last column is the true plant's own minimum time
on the path (the physical limit).  The lab2 rows run one parametric closed loop for
every plant (``LoopConfig(parametric_plant=True)``: the plant is data); the ur5 rows go
through ``execute()``, one library per plant.
"""

from __future__ import annotations

import argparse
import dataclasses

from timescale import execute, load_path, load_robot, plan
from timescale.scenario import build, load_scenario
from timescale.simulation import run_config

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


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    head = ["plant", "nominal", "Algorithm 1", "Algorithm 2", "true min. time"]
    rows = lab2_rows() + ur5_rows()
    print("| " + " | ".join(head) + " |")
    print("|" + "|".join("---" for _ in head) + "|")
    for r in rows:
        print("| " + " | ".join(r) + " |")


if __name__ == "__main__":
    main()
