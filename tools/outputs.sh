#!/usr/bin/env bash
# Runs the `armbus` binary BIN through every user-visible output it has that needs neither a
# SocketCAN bus nor hours, and writes them all into OUTDIR, so that two builds can be compared
# byte for byte (tools/same-outputs.sh does that).
#
#   bash tools/outputs.sh BIN OUTDIR
#
#   BIN     the armbus binary (e.g. target/release/armbus)
#   OUTDIR  where to write; created, and must be empty or absent
#
# What goes into OUTDIR (each command's standard output in STEM.out, its standard error in
# STEM.err, one line "STATUS armbus ARGS" per command in exit-codes.txt, in the order run):
#   help/         `armbus --help`, `--version` and every subcommand's `--help`
#   demo/         `armbus demo --scenario S --out demo` for every built-in scenario S (all the files it
#                 writes: trajectory.csv, summary.json, bus.log, torques and figures, PNG and SVG)
#   armbus-out/   `armbus demo` with no arguments (the paper's two simulations into its default folder)
#   demo-file/    `armbus demo --scenario inputs/harness-file.toml` (a scenario read from a file,
#                 with drive non-idealities and an injected fault; the file is written below)
#   demo-log/     `ARMBUS_LOG=debug armbus demo --scenario bus-fd-1khz` (the runtime's log lines)
#   decode/       `armbus decode` (text and --json) of every bus.log the demos wrote, with the
#                 scenario's profile, bus kind and local damping; one from standard input
#   dbc/ eds/ budget/ gains/ faults/ dynamics/ conformance/ fuzz/ soak/ errors/
#                 the other subcommands over their flags (see each section below)
#   inputs/       the files given to armbus (URDFs copied from this tree, the scenario file)
#
# Determinism: every command runs from inside OUTDIR with relative paths (the demo's printed
# "-> demo/S/LAW" and decode's file names are then the same for any OUTDIR), with a fixed
# environment (LC_ALL=C, TZ=UTC, ARMBUS_LOG unset unless given). The only run-to-run differences
# (host-sim's uses of Instant::now read, two runs of this script diffed: identical after this) are
# wall-clock figures, normalised here:
#   - demo's standard output "... simulated in 0.51 s; ..."  -> "simulated in <wall> s"
#   - fuzz's and faults' standard error "... in 10.4 s"      -> "in <wall> s"
#   - soak's JSON "wall_s": 0.80125099                        -> "wall_s": "<wall>"
# Nothing else is excluded. Not run: `sim`, `control`, `conformance` on a real interface and
# `faults --socketcan` (need SocketCAN), the long `soak`/`fuzz` of tests/run.sh (hours).
#
# One failing command does not stop the script: its status goes into exit-codes.txt (gains exits
# 1 for an unstable loop, --check 1 for a budget that does not fit, errors 2; 124 a command that
# ran past 120 s, which none does: the longest, fuzz, takes ~10 s). The script itself
# exits non-zero only on a usage error. Takes about a minute and a half on 2 cores, ~1 GB.
set -euo pipefail

if [ $# -ne 2 ]; then
  echo "usage: bash tools/outputs.sh BIN OUTDIR" >&2
  exit 2
fi
BIN="$(realpath "$1")"
OUTDIR="$2"
[ -x "$BIN" ] || { echo "outputs.sh: $BIN is not an executable" >&2; exit 2; }
if [ -e "$OUTDIR" ] && [ -n "$(ls -A "$OUTDIR")" ]; then
  echo "outputs.sh: $OUTDIR is not empty" >&2
  exit 2
fi
REPO="$(cd "$(dirname "$0")/.." && pwd)"   # the tree holding this script: its URDFs are inputs
mkdir -p "$OUTDIR"
cd "$OUTDIR"

export LC_ALL=C TZ=UTC
unset ARMBUS_LOG
: >exit-codes.txt

# run STEM [VAR=VALUE]... ARG...: runs "$BIN" ARG... (with the environment VAR=VALUE given),
# standard output to STEM.out, standard error to STEM.err, standard input from $STDIN
# (default /dev/null); appends "STATUS [VAR=VALUE ]armbus ARG..." to exit-codes.txt. Never fails.
STDIN=/dev/null
run() {
  local stem=$1 rc=0
  shift
  local envs=()
  while [ $# -gt 0 ] && [[ $1 == [A-Z_]*=* ]]; do envs+=("$1"); shift; done
  mkdir -p "$(dirname "$stem")"
  env ${envs[@]+"${envs[@]}"} timeout 120 "$BIN" "$@" >"$stem.out" 2>"$stem.err" <"$STDIN" || rc=$?
  echo "$rc ${envs[*]+${envs[*]} }armbus $*" >>exit-codes.txt
}

# auto SUB ARG...: run with the stem SUB/<ARG... joined by "_", leading dashes dropped, "/" as
# "~">, or SUB/default without arguments; the subcommand SUB is the first argument given to armbus.
auto() {
  local sub=$1
  shift
  local stem=default
  if [ $# -gt 0 ]; then
    stem="$(printf '%s_' "$@" | sed -e 's/^-*//; s/_-*/_/g; s/_$//; s#/#~#g; s/[^A-Za-z0-9.,=~_+-]/-/g')"
  fi
  run "$sub/$stem" "$sub" "$@"
}

# Wall-clock figures (see the header), rewritten in place.
normalise_wall() {
  local f
  for f in "$@"; do
    [ -f "$f" ] || continue
    sed -E -i \
      -e 's/ simulated in [0-9]+(\.[0-9]+)? s;/ simulated in <wall> s;/' \
      -e 's/ in [0-9]+(\.[0-9]+)? s$/ in <wall> s/' \
      -e 's/("wall_s": )[-+0-9.eE]+/\1"<wall>"/' \
      "$f"
  done
}

# The built-in scenarios (compiled into the binary), and for each the decode flags of its bus.log:
# profile, bus kind (the ideal in-process bus records CAN FD frames), drive-local damping.
SCENARIOS=(
  paper-sim1 paper-sim2 wall-contact bus-fd-1khz bus-classic-500hz bus-classic-100hz
  paper-sim1-fd-1khz paper-sim2-fd-1khz paper-sim2-classic-500hz bus-fd-1khz-real-drive
  openarm-fd openarm-classic cia402-classic cia402-classic-damped
)
declare -A DECODE=(
  [paper-sim1]="--bus fd"
  [paper-sim2]="--bus fd"
  [wall-contact]="--bus fd"
  [bus-fd-1khz]="--bus fd"
  [bus-classic-500hz]="--bus classic"
  [bus-classic-100hz]="--bus classic"
  [paper-sim1-fd-1khz]="--bus fd --local-damping"
  [paper-sim2-fd-1khz]="--bus fd --local-damping"
  [paper-sim2-classic-500hz]="--bus classic --local-damping"
  [bus-fd-1khz-real-drive]="--bus fd --local-damping"
  [openarm-fd]="--profile damiao --bus fd"
  [openarm-classic]="--profile damiao --bus classic"
  [cia402-classic]="--profile cia402 --bus classic"
  [cia402-classic-damped]="--profile cia402 --bus classic --local-damping"
  [harness-file]="--bus fd --local-damping"
)

# ---- inputs: URDFs of this tree, and a scenario file of our own -------------------------------
mkdir -p inputs
cp "$REPO/tests/data/r2-arm/r2_arm.urdf" inputs/r2_arm.urdf
cp "$REPO/host-sim/arms/openarm/openarm_v10_arm.urdf" inputs/openarm_v10_arm.urdf
cp "$REPO/tests/data/panda/panda.urdf" inputs/panda.urdf
cat >inputs/harness-file.toml <<'EOF'
# tools/outputs.sh: a scenario from a file, with what the built-in ones use little of: gravity,
# Coulomb and viscous friction, seeded measurement noise, torque saturation and a delay fault.
# Eq 19 (min-accel) ends in a safe stop on it (J3's velocity limit), which is declared.
name = "harness-file"
duration_s = 2.0
expect_safe_stop = true
[arm]
builtin = "r2"
gravity = [0.0, 0.0, -9.81]
[bus]
kind = "fd"
nominal_bps = 1000000
data_bps = 5000000
[control]
period_us = 1000
laws = ["gauss", "min-accel"]
[drive]
local_damping = true
torque_lag_s = 0.0002
torque_saturation_nm = 60.0
encoder_counts_per_rev = 131072
viscous_nm_s_rad = 0.05
coulomb_nm = 0.02
noise_position_rad = 0.00001
noise_velocity_rad_s = 0.0001
seed = 11
[gains]
K = 86.0
B = 34.4
Kj = [0.0, 0.0, 86.0, 0.0, 0.0, 0.0, 0.0]
Bj = [0.43, 0.43, 11.18, 0.43, 0.43, 0.43, 0.43]
[start]
q = [0.0, 0.3, 0.0, 1.5707963267948966, 0.0, 0.2, 0.0]
[[force]]
kind = "step"
t_s = 0.3
wrench = [0.0, 0.0, 8.6, 0.0, 0.0, 0.0]
[[fault]]
kind = "delay"
t_s = 0.5
duration_s = 0.2
rate = 0.01
delay_us = 200
seed = 7
EOF

# ---- help ----------------------------------------------------------------------------------------
run help/armbus --help
run help/version --version
for sub in budget demo sim control faults fuzz soak conformance decode dynamics gains dbc eds; do
  run "help/$sub" "$sub" --help
done
run help/help help
run help/help-demo help demo

# ---- demo ----------------------------------------------------------------------------------------
for s in "${SCENARIOS[@]}"; do
  run "demo/$s" demo --scenario "$s" --out demo
done
run demo-default demo                                   # no arguments: ./armbus-out/
run demo-file/harness-file demo --scenario inputs/harness-file.toml --out demo-file
run demo-log/bus-fd-1khz ARMBUS_LOG=debug demo --scenario bus-fd-1khz --out demo-log
normalise_wall demo/*.out demo-default.out demo-file/*.out demo-log/*.out

# ---- decode: every bus.log the demos wrote ------------------------------------------------------
for log in demo/*/*/bus.log demo-file/*/*/bus.log; do
  s="$(basename "$(dirname "$(dirname "$log")")")"
  law="$(basename "$(dirname "$log")")"
  read -r -a flags <<<"${DECODE[$s]}"
  run "decode/$s-$law" decode "${flags[@]}" "$log"
  # --json has the armbus profile's DBC names only (errors/ shows the refusal of the others)
  if [[ ${DECODE[$s]} != *--profile* ]]; then
    run "decode/$s-$law.json" decode "${flags[@]}" --json "$log"
  fi
done
STDIN=demo/bus-classic-500hz/gauss/bus.log run decode/stdin-bus-classic-500hz-gauss decode --bus classic -
# The same log with the wrong flags: what decode says about frames it cannot read.
run decode/wrong-bus-fd-1khz-as-classic decode --bus classic demo/bus-fd-1khz/gauss/bus.log
run decode/wrong-openarm-fd-as-armbus decode --bus fd demo/openarm-fd/gauss/bus.log

# ---- dbc -----------------------------------------------------------------------------------------
auto dbc
auto dbc --local-damping
auto dbc --profile armbus
auto dbc --profile damiao
auto dbc --profile cia402
for j in 1 2 6 7 8 12 31; do
  auto dbc --joints "$j"
  auto dbc --joints "$j" --local-damping
done
auto dbc --profile damiao --joints 8

# ---- eds -----------------------------------------------------------------------------------------
auto eds
auto eds --rated-torque-mnm 2500
auto eds --rated-torque-mnm 1
auto eds --rated-torque-mnm 4294967295

# ---- budget --------------------------------------------------------------------------------------
for p in armbus damiao cia402; do
  for b in classic fd; do
    for d in "" --local-damping; do
      auto budget --profile "$p" --bus "$b" $d --json
      auto budget --profile "$p" --bus "$b" $d
    done
  done
done
auto budget
auto budget --json
# tests/run.sh's budget targets (text, --check; the last one must be refused)
auto budget --bus fd --nominal 1000000 --data 5000000 --joints 7 --rate-hz 1000 --check
auto budget --bus classic --nominal 1000000 --joints 7 --rate-hz 500 --check
auto budget --profile damiao --bus fd --joints 8 --rate-hz 565 --check
auto budget --profile damiao --bus classic --joints 8 --rate-hz 272 --check
auto budget --profile cia402 --bus classic --joints 7 --rate-hz 285 --check
auto budget --profile cia402 --bus classic --joints 7 --rate-hz 256 --local-damping --check
auto budget --bus fd --nominal 1000000 --data 5000000 --joints 7 --rate-hz 1000 --local-damping --check
auto budget --bus classic --nominal 1000000 --joints 7 --rate-hz 500 --local-damping --check
auto budget --bus classic --nominal 1000000 --joints 7 --rate-hz 1000 --check
# the same as JSON, and the README's tables (Damiao motors per rate; CiA 402 drives)
auto budget --bus fd --joints 7 --rate-hz 1000 --local-damping --json
auto budget --bus classic --joints 7 --rate-hz 500 --local-damping --json
auto budget --profile damiao --bus fd --joints 8 --rate-hz 565 --json
auto budget --profile damiao --bus classic --joints 8 --rate-hz 272 --json
auto budget --profile cia402 --bus classic --joints 7 --rate-hz 288 --json
auto budget --profile cia402 --bus classic --joints 7 --rate-hz 258 --local-damping --json
for n in 1 2 4 7 8 15; do
  auto budget --profile damiao --bus fd --joints "$n" --json
  auto budget --profile damiao --bus classic --joints "$n" --json
done
for n in 1 6 12 31; do
  auto budget --joints "$n" --json
done
# the other flags
auto budget --no-brs --json
auto budget --bus fd --nominal 500000 --data 2000000 --rate-hz 500 --json
auto budget --compute-us 200 --drive-latency-us 120 --master-jitter-us 25 --heartbeat-ms 20 --json
auto budget --bus classic --rate-hz 250 --heartbeat-ms 10 --local-damping

# ---- gains ---------------------------------------------------------------------------------------
for s in "${SCENARIOS[@]}"; do
  auto gains --scenario "$s" --json
  auto gains --scenario "$s"
done
auto gains --scenario inputs/harness-file.toml --json
# tests/run.sh's and the README's variants
for f in "" --json; do
  auto gains --scenario paper-sim2 --period-us 1000 $f
  auto gains --scenario paper-sim2-fd-1khz --local-damping off $f
  auto gains --scenario cia402-classic-damped --local-damping off $f
  auto gains --scenario paper-sim2 --local-damping on $f
done
for dp in 0 1 2 3; do
  auto gains --scenario paper-sim2-fd-1khz --delay-periods "$dp" --json
done
auto gains --scenario paper-sim2-fd-1khz --extra-delay-us 150 --json
# (--local-loop-hz 5000 is left out: on this scenario it ran for more than 14 minutes at cc1a53f)
auto gains --scenario paper-sim2-fd-1khz --local-loop-hz 10000 --json
auto gains --scenario paper-sim2-fd-1khz --local-loop-hz 40000 --json
auto gains --scenario paper-sim2-fd-1khz --damping-fraction 0.5 --json
auto gains --scenario openarm-classic --period-us 2000 --json
auto gains --scenario cia402-classic-damped --period-us 2000 --delay-periods 2 --json

# ---- faults --------------------------------------------------------------------------------------
for p in armbus cia402 damiao; do
  auto faults --profile "$p"
  auto faults --profile "$p" --json
  auto faults --profile "$p" --out "faults/table-$p.md"
done
run faults/log-armbus ARMBUS_LOG=debug faults
normalise_wall faults/*.err

# ---- dynamics ------------------------------------------------------------------------------------
Q=0.1,0.2,-0.3,1.2,0.4,-0.5,0.6
QD=0.3,-0.2,0.1,0.4,-0.1,0.2,-0.3
run dynamics/builtin-zero dynamics --q 0,0,0,0,0,0,0
run dynamics/builtin-home dynamics --q 0,0,0,1.5707963267948966,0,0,0 --json
run dynamics/builtin dynamics --q "$Q" --qd "$QD"
run dynamics/builtin.json dynamics --q "$Q" --qd "$QD" --json
run dynamics/builtin-gravity.json dynamics --q "$Q" --qd "$QD" --gravity 0,-9.81,0 --json
run dynamics/r2-urdf.json dynamics --urdf inputs/r2_arm.urdf --q "$Q" --qd "$QD" --json
run dynamics/openarm dynamics --urdf inputs/openarm_v10_arm.urdf --tip openarm_tool --q "$Q" --qd "$QD"
run dynamics/openarm.json dynamics --urdf inputs/openarm_v10_arm.urdf --tip openarm_tool --q "$Q" --qd "$QD" --json
run dynamics/panda dynamics --urdf inputs/panda.urdf --tip panda_hand_tcp --fix panda_finger_joint1 --fix panda_finger_joint2 --q "$Q" --qd "$QD"
run dynamics/panda.json dynamics --urdf inputs/panda.urdf --tip panda_hand_tcp --fix panda_finger_joint1 --fix panda_finger_joint2 --q "$Q" --qd "$QD" --json
run dynamics/openarm-no-tip dynamics --urdf inputs/openarm_v10_arm.urdf --q "$Q"

# ---- conformance on the in-process bus (virtual clock; no SocketCAN) ------------------------------
for p in armbus damiao cia402; do
  for role in drive master; do
    auto conformance --bus in-process --role "$role" --profile "$p"
    auto conformance --bus in-process --role "$role" --profile "$p" --json
  done
done
for q in no-boot-heartbeat enables-from-safe-state skips-replies no-watchdog accepts-bad-crc \
  accepts-refused-writes ignores-estop ignores-damping-max slow; do
  auto conformance --bus in-process --role drive --quirk "$q"
done
for q in slow-clock jitters bad-crc skips-counter early-torque holds-forever ignores-faults \
  no-gain-check exceeds-damping-max; do
  auto conformance --bus in-process --role master --quirk "$q"
done
for q in ignores-scale skips-watchdog starves-in-bring-up no-disable double-command ignores-faults \
  ignores-silence; do
  auto conformance --bus in-process --role master --profile damiao --quirk "$q"
done
for q in skips-device-type skips-heartbeat skips-max-torque skips-mode-readback ignores-rated-torque \
  no-disable drops-sync double-command long-rpdo ignores-faults ignores-silence ignores-heartbeat; do
  auto conformance --bus in-process --role master --profile cia402 --quirk "$q"
done
for s in bus-classic-500hz bus-classic-100hz paper-sim2-fd-1khz paper-sim2-classic-500hz bus-fd-1khz-real-drive; do
  auto conformance --bus in-process --role master --scenario "$s"
done
auto conformance --bus in-process --role master --scenario bus-fd-1khz --law min-accel --json
auto conformance --bus in-process --role master --profile damiao --scenario openarm-classic
auto conformance --bus in-process --role master --profile cia402 --scenario cia402-classic-damped
auto conformance --bus in-process --role master --damping-max-nm-s-rad 5 --scenario paper-sim2-fd-1khz

# ---- fuzz and soak (short, seeded) ---------------------------------------------------------------
auto fuzz --frames 20000 --seed 7
auto fuzz --frames 5000 --seed 20261213 --loader-inputs 2000
auto soak --seconds 20 --seed 7
auto soak --seconds 10 --seed 7 --scenario paper-sim2-fd-1khz --max-impulse-n 40
auto soak --seconds 10 --seed 3 --scenario cia402-classic --max-force-n 10
auto soak --seconds 10 --seed 3 --scenario openarm-fd
normalise_wall fuzz/*.err soak/*.out

# ---- errors: what the user sees on bad input -----------------------------------------------------
run errors/demo-unknown-scenario demo --scenario no-such-scenario --out errors/demo
run errors/gains-unknown-scenario gains --scenario no-such-scenario
run errors/decode-missing-file decode no-such-file.log
run errors/budget-too-many-joints budget --joints 32
run errors/budget-damiao-too-many-motors budget --profile damiao --joints 16
run errors/eds-zero-torque eds --rated-torque-mnm 0
run errors/dynamics-wrong-length dynamics --q 0,0,0
run errors/decode-json-damiao decode --profile damiao --json demo/openarm-fd/gauss/bus.log
run errors/unknown-subcommand frobnicate
run errors/no-subcommand

echo "outputs.sh: $(find . -type f | wc -l) files in $OUTDIR ($(grep -c . exit-codes.txt) commands)"
