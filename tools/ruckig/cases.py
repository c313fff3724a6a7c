#!/usr/bin/env python3
"""The Ruckig anchor of `armbus motion` (docs/motion.md): seeded random moves, each planned by the
PyPI `ruckig` package, written as JSON (inputs and Ruckig's durations) to standard output.

The committed tests/motion/ruckig_cases.json is this script's output; the integration test
tests/tests/motion.rs plans every case with the firmware's generator and compares. CI re-runs this
script in a venv (tests/run.sh) and checks the committed file equals its output.

Usage: python3 tools/ruckig/cases.py > tests/motion/ruckig_cases.json
"""
import json
import random
import sys

from ruckig import InputParameter, Result, Ruckig, Trajectory

SEED = 20261225


def r6(x):
    """Inputs rounded to 6 significant digits, so that the text is the value."""
    return float(f"{x:.6g}")


def limits(rng):
    return {
        "vmax": r6(10 ** rng.uniform(-1.5, 1.0)),
        "amax": r6(10 ** rng.uniform(-1.0, 1.5)),
        "jmax": r6(10 ** rng.uniform(-0.5, 2.5)),
    }


def rest_axis(rng):
    ax = limits(rng)
    p0 = r6(rng.uniform(-1.0, 1.0))
    # Distances over six decades: every profile type (with and without a_max and v_max).
    d = 10 ** rng.uniform(-4.0, 1.0) * rng.choice([-1.0, 1.0])
    ax.update({"p0": p0, "v0": 0.0, "a0": 0.0, "pf": r6(p0 + d), "vf": 0.0})
    return ax


def moving_axis(rng, with_velocity=False):
    while True:
        ax = limits(rng)
        v0 = r6(rng.uniform(-1.0, 1.0) * ax["vmax"])
        a0 = r6(rng.uniform(-1.0, 1.0) * ax["amax"])
        # States from which the velocity limit can be kept: |v0 + a0|a0|/(2 j)| <= vmax.
        if abs(v0 + a0 * abs(a0) / (2.0 * ax["jmax"])) <= ax["vmax"] * (1.0 - 1e-6):
            break
    p0 = r6(rng.uniform(-1.0, 1.0))
    d = 10 ** rng.uniform(-4.0, 1.0) * rng.choice([-1.0, 1.0])
    vf = r6(rng.uniform(-0.9, 0.9) * ax["vmax"]) if with_velocity else 0.0
    ax.update({"p0": p0, "v0": v0, "a0": a0, "pf": r6(p0 + d), "vf": vf})
    return ax


def ruckig_durations(axes):
    n = len(axes)
    otg = Ruckig(n)
    inp = InputParameter(n)
    inp.current_position = [a["p0"] for a in axes]
    inp.current_velocity = [a["v0"] for a in axes]
    inp.current_acceleration = [a["a0"] for a in axes]
    inp.target_position = [a["pf"] for a in axes]
    inp.target_velocity = [a["vf"] for a in axes]
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = [a["vmax"] for a in axes]
    inp.max_acceleration = [a["amax"] for a in axes]
    inp.max_jerk = [a["jmax"] for a in axes]
    traj = Trajectory(n)
    res = otg.calculate(inp, traj)
    if res not in (Result.Working, Result.Finished):
        raise RuntimeError(f"ruckig refused {axes}: {res}")
    return traj.duration, list(traj.independent_min_durations)


def main():
    rng = random.Random(SEED)
    cases = []
    # Rest to rest: 400 single-axis, 400 synchronised 3-axis, 300 synchronised 7-axis.
    for dofs, count in ((1, 400), (3, 400), (7, 300)):
        for _ in range(count):
            cases.append(("rest", [rest_axis(rng) for _ in range(dofs)]))
    # Moving states: 400 single-axis to rest, 200 arriving with a velocity (a streamed target's).
    for _ in range(400):
        cases.append(("moving", [moving_axis(rng)]))
    for _ in range(200):
        cases.append(("moving", [moving_axis(rng, with_velocity=True)]))
    keys = ("p0", "v0", "a0", "pf", "vf", "vmax", "amax", "jmax")
    lines = []
    for kind, axes in cases:
        duration, per_axis = ruckig_durations(axes)
        case = {
            "kind": kind,
            "axes": [[a[k] for k in keys] for a in axes],
            "ruckig_duration_s": float(f"{duration:.12e}"),
            "ruckig_axis_durations_s": [float(f"{d:.12e}") for d in per_axis],
        }
        lines.append(json.dumps(case, separators=(",", ":")))
    # One case a line: a diff of the file names the cases that changed.
    head = json.dumps({"seed": SEED, "generator": "tools/ruckig/cases.py", "axis_columns": keys})
    sys.stdout.write(head[:-1] + ', "cases": [\n' + ",\n".join(lines) + "\n]}\n")

if __name__ == "__main__":
    main()
