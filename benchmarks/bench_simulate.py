"""Benchmark of the simulators: batch speed, accuracy against DOP853, energy drift.

Run ``python benchmarks/bench_simulate.py`` (about three minutes on the 2-core machines). It prints
the figures and writes ``benchmarks/results/simulate.md``:

- speed: 1,000 cart-double rollouts of 20 s (dt = 0.075, 267 steps), random forces within the
  +-20 N bound, zero-order hold, one NumPy batch;
- accuracy: over 5 s of random actions (8 seeds; the full, half and a quarter of the tables'
  bounds), the largest state deviation of :func:`pilco_cli.systems.integrate.step` from
  ``solve_ivp(DOP853, rtol=atol=1e-12)``, each interval integrated separately. Also reported: how
  far that reference lies from DOP853 at rtol=atol=1e-14, which shows where 1e-8 is a meaningful
  target. The unicycle is compared until it reaches the task's abort limit (|theta| or |psi_f| =
  pi/3);
- energy: the largest relative drift of the total energy over 10 s without friction and input.
"""

from __future__ import annotations

import dataclasses
import os
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from pilco_cli.catalog import SYSTEM_KINDS
from pilco_cli.store import software_versions
from pilco_cli.systems import get_system, simulate, step
from pilco_cli.systems.integrate import substep_count

RESULTS = Path(__file__).parent / "results" / "simulate.md"
INTERVALS = {"cartpole": 0.1, "pendubot": 0.075, "cartdouble": 0.075, "unicycle": 0.05}
BOUNDS = {"cartpole": [10.0], "pendubot": [3.5], "cartdouble": [20.0], "unicycle": [10.0, 50.0]}


def batch_speed(batch: int = 1000, steps: int = 267) -> dict:
    """Wall and CPU seconds of one batched cart-double simulation."""
    system = get_system("cartdouble")
    params = system.default_params()
    rng = np.random.default_rng(0)
    x0 = np.zeros((batch, 6))
    x0[:, 4:] = np.pi
    x0 += 0.1 * rng.normal(size=x0.shape)

    def controller(observed, t):
        return rng.uniform(-20.0, 20.0, (observed.shape[0], 1))

    wall, cpu = time.perf_counter(), time.process_time()
    result = simulate(system, params, x0, controller, steps, 0.075, "zero_order", 0.0, rng)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    assert np.isfinite(result.states).all()
    return {"batch": batch, "steps": steps, "wall_s": wall, "cpu_s": cpu}


def start_state(kind: str, rng: np.random.Generator) -> np.ndarray:
    system = get_system(kind)
    if kind == "unicycle":
        x = np.zeros(12)
        x[[0, 1, 2, 3, 4, 7, 8, 9, 10, 11]] = 0.25 * rng.normal(size=10)
        return x
    x = 0.1 * rng.normal(size=system.layout.state_dim)
    if kind != "cartpole":
        x[list(system.layout.angle_indices)] += np.pi
    return x


def accuracy(kind: str, fraction: float, seed: int, hold: str = "zero_order") -> dict:
    """Deviations over 5 s of random actions (or until the unicycle's abort limit)."""
    system = get_system(kind)
    params = system.default_params()
    dt = INTERVALS[kind]
    rng = np.random.default_rng(seed)
    x0 = start_state(kind, rng)
    steps = round(5.0 / dt)
    actions = rng.uniform(-1, 1, (steps, len(BOUNDS[kind]))) * np.array(BOUNDS[kind]) * fraction
    starts = actions if hold == "zero_order" else np.vstack([np.zeros_like(actions[:1]), actions])

    def reference(tolerance):
        x, trajectory = x0, [x0]
        for start, end in zip(starts, actions, strict=False):
            slope = (end - start) / dt
            x = solve_ivp(
                lambda tau, y, s=start, k=slope: system.dxdt(y, s + k * tau, params),
                (0.0, dt), x, method="DOP853", rtol=tolerance, atol=tolerance,
            ).y[:, -1]  # fmt: skip
            trajectory.append(x)
            if kind == "unicycle" and np.any(np.abs(x[[7, 10]]) > np.pi / 3):
                break
        return np.array(trajectory)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # rtol = 1e-14 is raised to 2.2e-14 with a warning
        coarse, fine = reference(1e-12), reference(1e-14)
    x, ours = x0, [x0]
    for start, end in zip(starts[: len(coarse) - 1], actions, strict=False):
        x = step(system, params, x, start, dt, hold, next_action=end)
        ours.append(x)
    ours = np.array(ours)
    rates = [i for i, name in enumerate(system.layout.state_names) if name.startswith("d")]
    return {
        "transitions": len(coarse) - 1,
        "ours_vs_1e-12": float(np.abs(ours - coarse).max()),
        "1e-12_vs_1e-14": float(np.abs(coarse - fine).max()),
        "ours_vs_1e-14": float(np.abs(ours - fine).max()),
        "max_rate": float(np.abs(fine[:, rates]).max()),
    }


def energy_drift(kind: str, count: int = 20) -> float:
    """Largest relative energy drift over 10 s from ``count`` states, no friction, no input."""
    system = get_system(kind)
    params = system.default_params()
    if hasattr(params, "b"):
        params = dataclasses.replace(params, b=0.0)
    rng = np.random.default_rng(1)
    layout = system.layout
    if kind == "unicycle":  # frame hanging below the axle: the unicycle cannot stand uncontrolled
        x = np.zeros((count, 12))
        x[:, [0, 1, 2, 3, 4, 7, 10]] = 0.3 * rng.normal(size=(count, 7))
        x[:, 10] += np.pi
    else:
        x = rng.normal(size=(count, layout.state_dim))
        angles = list(layout.angle_indices)
        x[:, angles] = rng.uniform(-np.pi, np.pi, (count, len(angles)))
    u = np.zeros((count, len(system.action_names(params))))
    energy0 = system.energy(x, params)
    drift = np.zeros(count)
    for _ in range(200):
        x = step(system, params, x, u, 0.05)
        drift = np.maximum(drift, np.abs(system.energy(x, params) - energy0))
    return float(np.max(drift / np.abs(energy0)))


def main() -> None:
    lines = [
        "# Simulator benchmark (`benchmarks/bench_simulate.py`)",
        "",
        f"Machine: {os.cpu_count()} cores, load average at start "
        f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}; {software_versions()}.",
        "",
        "Integrator: Butcher's 7-stage 6th-order Runge-Kutta, fixed substeps of at most "
        "`max_substep` per control interval:",
        "",
        "| system | dt (s) | max_substep (s) | substeps per interval |",
        "| --- | --- | --- | --- |",
    ]
    for kind in SYSTEM_KINDS:
        system, dt = get_system(kind), INTERVALS[kind]
        count = substep_count(system, dt)
        lines.append(f"| {kind} | {dt} | {system.max_substep} | {count} |")
    print("\n".join(lines))

    speed = batch_speed()
    speed_lines = [
        "",
        "## Speed",
        "",
        f"{speed['batch']} cart-double rollouts x {speed['steps']} steps (20 s at dt = 0.075 s), "
        f"random forces, zero-order hold: **{speed['wall_s']:.1f} s wall**, "
        f"{speed['cpu_s']:.1f} s CPU (target: under 60 s).",
    ]
    print("\n".join(speed_lines))
    lines += speed_lines

    accuracy_lines = [
        "",
        "## Accuracy over 5 s of random actions",
        "",
        "Largest absolute state deviation over the rollout (8 seeds, worst shown). `ours` is",
        "`step`; `ref12` / `ref14` are DOP853 at rtol = atol = 1e-12 / 1e-14. Where ref12 and",
        "ref14 differ by 1e-8 or more, the motion is too chaotic for a 1e-8 comparison to mean",
        "anything: the reference itself is not that accurate. Fraction = share of the tables'",
        "input bounds. The unicycle runs until its abort limit (transitions shown).",
        "",
        "| system | hold | fraction | ours vs ref12 | ref12 vs ref14 | ours vs ref14 | "
        "max rate (rad/s) | transitions |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    print("\n".join(accuracy_lines[1:]))
    cases = [(kind, fraction, "zero_order") for kind in SYSTEM_KINDS for fraction in (1, 0.5, 0.25)]
    cases += [(kind, 0.25, "first_order") for kind in SYSTEM_KINDS]
    for kind, fraction, hold in cases:
        runs = [accuracy(kind, fraction, seed, hold) for seed in range(8)]
        worst = {key: max(run[key] for run in runs) for key in runs[0]}
        fewest = min(run["transitions"] for run in runs)
        row = (
            f"| {kind} | {hold} | {fraction} | {worst['ours_vs_1e-12']:.1e} | "
            f"{worst['1e-12_vs_1e-14']:.1e} | {worst['ours_vs_1e-14']:.1e} | "
            f"{worst['max_rate']:.1f} | {fewest}-{worst['transitions']} |"
        )
        print(row, flush=True)
        accuracy_lines.append(row)
    lines += accuracy_lines

    energy_lines = [
        "",
        "## Energy drift over 10 s (no friction, no input, 20 states)",
        "",
        "Largest relative drift |E(t) - E(0)| / |E(0)|. The unicycle swings with its frame",
        "hanging below the axle. It cannot stand for 10 s without control, and its coordinates",
        "are singular when it lies flat.",
        "",
        "| system | relative drift |",
        "| --- | --- |",
    ]
    for kind in SYSTEM_KINDS:
        energy_lines.append(f"| {kind} | {energy_drift(kind):.1e} |")
    print("\n".join(energy_lines))
    lines += energy_lines
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text("\n".join(lines) + "\n")
    print(f"\nwrote {RESULTS}")


if __name__ == "__main__":
    main()
