#!/usr/bin/env bash
# Instructions per call, counted by callgrind: pinocchio's four calls (CRBA + non-linear effects +
# frame Jacobian + classical acceleration) against armbus' Eq 20 step, Eq 19 step and Eq 20 step
# with its velocity-gain diagonal, each over the same 64 states in turn. Each count is the
# difference of two runs (N2 and N1 calls, divided by N2 − N1), so that loading the URDF, building
# the states and the process's own start cancel. The count does not depend on the machine or its
# load, only on the two binaries; run.sh's time ratio is this ratio times the ratio of the two
# codes' instructions per cycle on the processor at hand (docs/control.md). Needs valgrind
# (installed on the first run) and what run.sh needs.
#
#   bash bench/pinocchio/instructions.sh    # venv in ${ARMBUS_PYENV:-/tmp/armbus-pin}
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
venv="${ARMBUS_PYENV:-/tmp/armbus-pin}"

. "$here/build.sh"  # sets bin, defines apt_install

command -v valgrind >/dev/null || apt_install valgrind
cd "$root"
cargo build -q --release -p armbus-firmware --example profile_step
ours="$root/target/release/examples/profile_step"
urdf="$root/tests/data/r2-arm/r2_arm.urdf"
n1=6400
n2=12800

# The instructions callgrind collected over a whole run of the command.
collected() {
    local out
    out="$(valgrind --tool=callgrind --callgrind-out-file=/dev/null "$@" 2>&1 >/dev/null)"
    awk '/Collected :/ {print $4}' <<<"$out"
}
# Instructions per call of a command whose call count stands as `--calls-here--` in its arguments.
per_call() {
    local a b
    a="$(collected "${@/--calls-here--/$n1}")"
    b="$(collected "${@/--calls-here--/$n2}")"
    [ -n "$a" ] && [ -n "$b" ] || { echo "instructions.sh: callgrind gave no count for $*" >&2; exit 1; }
    echo $(( (b - a) / (n2 - n1) ))
}
pin="$(per_call "$bin" "$urdf" tip --calls --calls-here--)"
eq20="$(per_call "$ours" --calls-here-- eq20)"
eq19="$(per_call "$ours" --calls-here-- eq19)"
diag="$(per_call "$ours" --calls-here-- damped)"
python3 - "$pin" "$eq20" "$eq19" "$diag" <<'PY'
import json, sys
pin, eq20, eq19, diag = (int(x) for x in sys.argv[1:])
print(f"instructions per call (callgrind): pinocchio four calls {pin}, armbus Eq 20 step {eq20} "
      f"({pin / eq20:.2f}x), Eq 19 step {eq19} ({pin / eq19:.2f}x), Eq 20 step + velocity-gain diagonal "
      f"{diag} ({pin / diag:.2f}x)")
print(json.dumps({"pinocchio_four_calls": pin, "eq20_step": eq20, "eq19_step": eq19,
                  "eq20_step_with_diagonal": diag, "ratio_eq20_step_with_diagonal": round(pin / diag, 3)}))
PY
