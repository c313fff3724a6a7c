#!/usr/bin/env bash
# Runs every armbus check: formatting, clippy, tests, docs and the no_std cross builds.
# Installs what it needs itself (the Cortex-M target). Usage: bash tests/run.sh
set -euo pipefail
cd "$(dirname "$0")/.."

# Each step's header says when it starts (seconds since this script started): where CI's time goes.
step() { printf '\n==> %s  [at %d s]\n' "$*" "$SECONDS"; }

step "toolchain: rustfmt, clippy, thumbv7em-none-eabihf"
rustup component add rustfmt clippy >/dev/null 2>&1 || true
rustup target add thumbv7em-none-eabihf

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy --workspace --all-targets -- -D warnings"
cargo clippy --workspace --all-targets -- -D warnings
cargo clippy -p armbus-protocol -p armbus-firmware --all-targets --features defmt -- -D warnings

step "cargo test --workspace"
mkdir -p target
cargo test --workspace 2>&1 | tee target/test-output.log
# The `armbus` binary this test build made (the workspace's features): every later step runs it, so
# none rebuilds armbus-sim alone with a different feature set (~110 s).
ARMBUS=$PWD/target/debug/armbus

step "cargo doc (warnings are errors)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps

step "no_std crates for thumbv7em-none-eabihf"
cargo build -p armbus-protocol -p armbus-firmware --target thumbv7em-none-eabihf
cargo build -p armbus-protocol -p armbus-firmware --target thumbv7em-none-eabihf --release --features defmt

step "the controller on an emulated Cortex-M7 (QEMU mps2-an500): f32 vs f64 torques, instructions, size"
bash firmware/qemu/run.sh

step "the board example (NUCLEO-H743ZI2, FDCAN 1/5 Mbit/s, defmt, probe-rs): fmt, clippy, build"
(cd firmware/boards/nucleo-h743zi && cargo fmt --check && cargo clippy --release -q -- -D warnings && cargo build --release -q \
  && echo "board example built: firmware/boards/nucleo-h743zi/target/thumbv7em-none-eabihf/release/armbus-nucleo-h743zi")

step "bus budget targets (armbus budget)"
"$ARMBUS" budget --bus fd --nominal 1000000 --data 5000000 --joints 7 --rate-hz 1000 --check
"$ARMBUS" budget --bus classic --nominal 1000000 --joints 7 --rate-hz 500 --check
# The OpenArm arm's Damiao bus (8 motors, docs/damiao.md): the rates in the README fit.
"$ARMBUS" budget --profile damiao --bus fd --joints 8 --rate-hz 565 --check
"$ARMBUS" budget --profile damiao --bus classic --joints 8 --rate-hz 272 --check
# CiA 402 over CANopen (docs/cia402.md §8): 7 drives on classic CAN fit at 285 Hz.
"$ARMBUS" budget --profile cia402 --bus classic --joints 7 --rate-hz 285 --check
# ... and at 256 Hz with the damping path's 8-byte RPDO1 (cia402-classic-damped, docs/cia402.md §17).
"$ARMBUS" budget --profile cia402 --bus classic --joints 7 --rate-hz 256 --local-damping --check
"$ARMBUS" budget --bus fd --nominal 1000000 --data 5000000 --joints 7 --rate-hz 1000 --local-damping --check
"$ARMBUS" budget --bus classic --nominal 1000000 --joints 7 --rate-hz 500 --local-damping --check
if "$ARMBUS" budget --bus classic --nominal 1000000 --joints 7 --rate-hz 1000 --check >/dev/null; then
  echo "classic CAN 1 kHz must be refused" >&2
  exit 1
fi

step "gain check (armbus gains): the paper's gains need a 10 kHz loop"
"$ARMBUS" gains --scenario paper-sim2
if "$ARMBUS" gains --scenario paper-sim2 --period-us 1000 >/dev/null; then
  echo "the paper's gains at 1 kHz must be refused" >&2
  exit 1
fi
"$ARMBUS" gains --scenario paper-sim2-fd-1khz
"$ARMBUS" gains --scenario paper-sim2-classic-500hz
if "$ARMBUS" gains --scenario paper-sim2-fd-1khz --local-damping off >/dev/null; then
  echo "the paper's gains at 1 kHz without drive-local damping must be refused" >&2
  exit 1
fi
# The paper's gains on CiA 402 drives at 256 Hz: stable on the damping path, refused in CST.
"$ARMBUS" gains --scenario cia402-classic-damped
if "$ARMBUS" gains --scenario cia402-classic-damped --local-damping off >/dev/null; then
  echo "the paper's gains at 256 Hz in cyclic synchronous torque must be refused" >&2
  exit 1
fi

step "the reference generator against Ruckig (docs/motion.md): tools/ruckig/cases.py re-run with the PyPI ruckig equals the committed tests/motion/ruckig_cases.json (the cargo test compared every case)"
python3 -c 'import ensurepip' 2>/dev/null || { apt-get update -q >/dev/null; apt-get install -y -q --no-install-recommends python3-venv >/dev/null; }
RKVENV=${ARMBUS_RUCKIG_VENV:-$HOME/.cache/armbus-ruckig}
[ -x "$RKVENV/bin/python" ] && "$RKVENV/bin/python" -c 'import ruckig; assert ruckig.__version__ == "0.19.4"' 2>/dev/null \
  || { python3 -m venv "$RKVENV" && "$RKVENV/bin/pip" install -q ruckig==0.19.4; }
"$RKVENV/bin/python" tools/ruckig/cases.py | cmp - tests/motion/ruckig_cases.json \
  || { echo "FAIL: tests/motion/ruckig_cases.json is not tools/ruckig/cases.py's output" >&2; exit 1; }

step "fuzz: 10^7 random frames into every decoder and 10^7 into a running master and drives (armbus fuzz); soak: 1 h of simulated time at bus rate under random disturbances (armbus soak), and 1 h of the paper's gains with drive-local damping under impulses up to 40 N"
# Three single-threaded runs of the one binary, the longest soak beside the other two (2 cores);
# each one's output is printed whole, in this order, and each one's exit status is judged.
LONG=target/long-runs; rm -rf "$LONG"; mkdir -p "$LONG"
"$ARMBUS" soak --seconds 3600 --seed 20261213 > "$LONG/soak.txt" 2>&1 & soak_pid=$!
{ rc=0; "$ARMBUS" fuzz --frames 10000000 --seed 20261213 > "$LONG/fuzz.txt" 2>&1 || rc=$?; echo $rc > "$LONG/fuzz.rc"
  rc=0; "$ARMBUS" soak --seconds 3600 --seed 20261213 --scenario paper-sim2-fd-1khz --max-impulse-n 40 > "$LONG/soak-damped.txt" 2>&1 || rc=$?
  echo $rc > "$LONG/soak-damped.rc"; } &
rest_pid=$!
soak_rc=0; wait $soak_pid || soak_rc=$?
wait $rest_pid || true
long_fail=0
for r in "fuzz:$(cat "$LONG/fuzz.rc")" "soak:$soak_rc" "soak-damped:$(cat "$LONG/soak-damped.rc")"; do
  name=${r%%:*}; rc=${r#*:}
  echo "--- armbus ${name}: exit status $rc"; cat "$LONG/$name.txt"
  [ "$rc" = 0 ] || long_fail=1
done
[ $long_fail = 0 ] || { echo "FAIL: fuzz or soak" >&2; exit 1; }

step "real SocketCAN end to end (tools/vcan.sh: native vcan, else a VM): armbus sim + armbus control"
ARMBUS_BIN=$ARMBUS bash tests/vcan/run.sh

echo
# One closing line over every test binary, for CI: "N passed, N failed".
awk '/^test result:/ { p += $4; f += $6 } END { printf "armbus: %d passed, %d failed\n", p, f }' target/test-output.log
