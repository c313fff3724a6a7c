#!/usr/bin/env bash
# armbus' Eq 19 / Eq 20 control step against pinocchio's C++ CRBA + non-linear effects + frame
# Jacobian + classical acceleration on the same URDF, in one session: criterion's medians of every
# part next to pinocchio's, then the headline ratio from paired rounds (the same median-of-batches
# method on both sides, alternated on one CPU; ARMBUS_ROUNDS, default 5). Needs network access to
# PyPI and Debian (first run only). instructions.sh counts both sides' instructions per call
# instead (callgrind), which the machine and its load do not move.
#
#   bash bench/pinocchio/run.sh            # venv in ${ARMBUS_PYENV:-/tmp/armbus-pin}
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
venv="${ARMBUS_PYENV:-/tmp/armbus-pin}"

. "$here/build.sh"  # sets bin

cd "$root"
cargo bench -q -p armbus-firmware --bench control_step >/dev/null 2>&1
pin_json="$("$bin" "$root/tests/data/r2-arm/r2_arm.urdf" tip)"
cargo bench -q -p armbus-firmware --bench control_step -- 'f64/eq' >/dev/null 2>&1

# The paired comparison: the same method on both sides (median of 51 batches of 20 000 calls over
# the same 64 states), in alternating rounds on one CPU, so that a noisy neighbour slows both.
cargo build -q --release -p armbus-firmware --example step_timing
# Each round runs fresh copies of both programs (and of pinocchio's two libraries, found first on
# LD_LIBRARY_PATH: the bench's RUNPATH yields to it): the same binary's time depends on which
# physical pages its code landed on, by up to 15 % on these machines (docs/control.md), and a
# file once read stays on the same pages for every later run. New copies draw new pages.
pin_cpu=""; command -v taskset >/dev/null && pin_cpu="taskset -c 0"
rounds="${ARMBUS_ROUNDS:-5}"
pin_lib="$(dirname "$(ldd "$bin" | awk '/libpinocchio_default/ {print $3}')")"
copies="$(mktemp -d)"
trap 'rm -rf "$copies"' EXIT
pairs=""
for k in $(seq "$rounds"); do
    mkdir "$copies/$k"
    cp "$bin" "$copies/$k/pinocchio_bench"
    cp "$pin_lib/libpinocchio_default.so" "$pin_lib/libpinocchio_parsers.so" "$copies/$k/"
    cp "$root/target/release/examples/step_timing" "$copies/$k/step_timing"
    p="$(LD_LIBRARY_PATH="$copies/$k:$pin_lib" $pin_cpu "$copies/$k/pinocchio_bench" "$root/tests/data/r2-arm/r2_arm.urdf" tip --four-only)"
    a="$($pin_cpu "$copies/$k/step_timing")"
    pairs="$pairs$p $a"$'\n'
    rm -rf "${copies:?}/$k"
done
python3 - "$pin_json" <<'PY'
import json, sys
pin = json.loads(sys.argv[1])
def median(name):
    with open(f"target/criterion/{name}/new/estimates.json") as f:
        return json.load(f)["median"]["point_estimate"]
names = ["fk_jacobian", "jdot_qd", "crba", "rnea_nle", "eq19_step", "eq20_step"]
rows = {n: median(f"f64_{n}") for n in names}
rows32 = {n: median(f"f32_{n}") for n in names}
print(f"pinocchio {pin['pinocchio']} (C++, -O3): crba {pin['crba_ns']:.0f} ns, nle {pin['nle_ns']:.0f} ns, "
      f"frame Jacobian {pin['frame_jacobian_ns']:.0f} ns, classical acceleration {pin['classical_acceleration_ns']:.0f} ns")
print(f"pinocchio, the four calls together: {pin['four_calls_ns']:.0f} ns")
for n in names:
    print(f"armbus {n:12s} f64 {rows[n]:8.0f} ns   f32 {rows32[n]:8.0f} ns")
for law in ["eq20_step", "eq19_step"]:
    print(f"criterion: ratio pinocchio four calls / armbus {law} (dynamics included): {pin['four_calls_ns'] / rows[law]:.2f}x")
PY
python3 - "$pairs" <<'PY'
import json, statistics, sys
# The ratios differ from one processor to the next for the same code (docs/control.md): a figure
# is quoted with the machine it was measured on.
cpu = {}
try:
    with open("/proc/cpuinfo") as f:
        for line in f:
            k, _, v = line.partition(":")
            cpu.setdefault(k.strip(), v.strip())
except OSError:
    pass
print(f"machine: {cpu.get('model name', '?')}, family {cpu.get('cpu family', '?')} model {cpu.get('model', '?')}; "
      f"both sides built for baseline x86-64 (SSE2)")
rounds = []
for line in sys.argv[1].strip().splitlines():
    pin_part, ours_part = line.split("} {")
    rounds.append((json.loads(pin_part + "}"), json.loads("{" + ours_part)))
print(f"paired rounds (same method both sides, alternating, one CPU): {len(rounds)}")
for k, (p, a) in enumerate(rounds, 1):
    print(f"  round {k}: pinocchio four calls {p['four_calls_ns']:7.0f} ns   armbus Eq 20 {a['eq20_step_ns']:6.0f} ns "
          f"({p['four_calls_ns'] / a['eq20_step_ns']:.2f}x)   Eq 19 {a['eq19_step_ns']:6.0f} ns "
          f"({p['four_calls_ns'] / a['eq19_step_ns']:.2f}x)   Eq 20 + diagonal {a['eq20_step_with_diagonal_ns']:6.0f} ns "
          f"({p['four_calls_ns'] / a['eq20_step_with_diagonal_ns']:.2f}x)")
med = statistics.median
for law, key in [("eq20_step", "eq20_step_ns"), ("eq19_step", "eq19_step_ns"),
                 ("eq20_step + velocity-gain diagonal", "eq20_step_with_diagonal_ns")]:
    ratio = med(p["four_calls_ns"] / a[key] for p, a in rounds)
    print(f"ratio pinocchio four calls / armbus {law} (dynamics included), median of the rounds: {ratio:.2f}x "
          f"(pinocchio median {med(p['four_calls_ns'] for p, _ in rounds):.0f} ns, armbus median {med(a[key] for _, a in rounds):.0f} ns)")
PY
