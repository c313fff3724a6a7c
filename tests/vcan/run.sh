#!/bin/bash
# End to end on real SocketCAN interfaces (tools/vcan.sh: native vcan, or a VM when the kernel has
# none): `armbus sim` and `armbus control` as two processes.
#
#  1. paper-sim2 in lockstep, 5 s at 10 kHz, Gauss on CAN FD (vcanfd0, MTU 72) and min-accel on
#     classic CAN (vcan0, MTU 16), and paper-sim2-fd-1khz (drive-local damping) on vcanfd0:
#     trajectory.csv byte-identical to the in-process `armbus demo`;
#  2. candump -L captures of bus-classic-500hz and bus-fd-1khz (1 s each): `armbus decode` reads
#     them with no malformed frame, and Python cantools decodes them with docs/armbus.dbc to the
#     same value as armbus, signal by signal (tests/vcan/dbc_check.py);
#  3. the conformance suite on vcan0: drive role against the simulated drive (and a broken one);
#     master role against `armbus control` in real time (and a broken one);
#  4. bus-fd-1khz in real time for 60 s (in a second VM, in parallel): cycle statistics into
#     rt-stats.json.
# Results go to ${ARMBUS_VCAN_OUT:-target/vcan}. Needs: can-utils, python3-venv (installed here).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
OUT=${ARMBUS_VCAN_OUT:-$ROOT/target/vcan}
rm -rf "$OUT"; mkdir -p "$OUT"
export DEBIAN_FRONTEND=noninteractive
need=()
command -v candump >/dev/null || need+=(can-utils)
python3 -c 'import ensurepip' 2>/dev/null || need+=(python3-venv)
command -v chrt >/dev/null || need+=(util-linux)
if [ ${#need[@]} -gt 0 ]; then apt-get update -q >/dev/null; apt-get install -y -q --no-install-recommends "${need[@]}" >/dev/null; fi
VENV=${ARMBUS_CANTOOLS_VENV:-$HOME/.cache/armbus-cantools}
[ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c 'import cantools' 2>/dev/null \
  || { python3 -m venv "$VENV" && "$VENV/bin/pip" install -q cantools; }

# The third-party Damiao client of the Damiao profile's check (tests/vcan/damiao_client.py).
DMVENV=${ARMBUS_DAMIAO_VENV:-$HOME/.cache/armbus-damiao}
[ -x "$DMVENV/bin/python" ] && "$DMVENV/bin/python" -c 'import damiao_motor' 2>/dev/null \
  || { python3 -m venv "$DMVENV" && "$DMVENV/bin/pip" install -q damiao-motor==1.0.6; }
export ARMBUS_DAMIAO_PY=$DMVENV/bin/python
# The third-party CANopen stack of the CiA 402 profile's check (tests/vcan/cia402_client.py).
COVENV=${ARMBUS_CANOPEN_VENV:-$HOME/.cache/armbus-canopen}
[ -x "$COVENV/bin/python" ] && "$COVENV/bin/python" -c 'import canopen; assert canopen.__version__ == "2.3.0"' 2>/dev/null \
  || { python3 -m venv "$COVENV" && "$COVENV/bin/pip" install -q canopen==2.3.0 python-can; }
export ARMBUS_CANOPEN_PY=$COVENV/bin/python
# tests/run.sh passes the binary its test build made; alone, this script builds it.
if [ -z "${ARMBUS_BIN:-}" ]; then cargo build -q -p armbus-sim; ARMBUS_BIN=$ROOT/target/debug/armbus; fi
export ARMBUS_BIN
bash tools/vcan.sh setup
echo "vcan: $(bash tools/vcan.sh mode) SocketCAN"

t0=$(date +%s)
bash tools/vcan.sh run -t 1500 -o "$OUT/lockstep" -- bash tests/vcan/inside.sh lockstep > "$OUT/lockstep.txt" 2>&1 &
lp=$!
RT_SECONDS=${RT_SECONDS:-60} bash tools/vcan.sh run -t 600 -o "$OUT/realtime" -- bash tests/vcan/inside.sh realtime \
  > "$OUT/realtime.txt" 2>&1 &
rp=$!
# Meanwhile, the in-process reference runs.
"$ARMBUS_BIN" demo --scenario paper-sim2 --out "$OUT/one" > "$OUT/one.txt"
"$ARMBUS_BIN" demo --scenario paper-sim2-fd-1khz --out "$OUT/one" >> "$OUT/one.txt"
"$ARMBUS_BIN" demo --scenario openarm-fd --scenario openarm-classic --out "$OUT/one" >> "$OUT/one.txt"
"$ARMBUS_BIN" demo --scenario cia402-classic --scenario cia402-classic-damped --out "$OUT/one" >> "$OUT/one.txt"
lrc=0; wait $lp || lrc=$?
rrc=0; wait $rp || rrc=$?
cat "$OUT/lockstep.txt"
echo "vcan: VMs done in $(( $(date +%s) - t0 )) s (lockstep rc=$lrc, realtime rc=$rrc)"
[ $lrc = 0 ] || { echo "FAIL: lockstep part"; exit 1; }
# The OpenArm pairs and the CiA 402 client in a third VM, alone on the machine (see inside.sh).
orc=0; bash tools/vcan.sh run -t 1200 -o "$OUT/openarm" -- bash tests/vcan/inside.sh openarm cia402 > "$OUT/openarm.txt" 2>&1 || orc=$?
cat "$OUT/openarm.txt"
[ $orc = 0 ] || { echo "FAIL: openarm/cia402 part"; exit 1; }

fail=0
for pair in "gauss two-fd paper-sim2 lockstep" "min-accel two-classic paper-sim2 lockstep" \
  "gauss two-fd-damped paper-sim2-fd-1khz lockstep" "gauss two-openarm-fd openarm-fd openarm" \
  "min-accel two-openarm-classic openarm-classic openarm" "gauss two-cia402 cia402-classic openarm" \
  "min-accel two-cia402-damped cia402-classic-damped openarm"; do
  set -- $pair
  a="$OUT/$4/$2/$3/$1/trajectory.csv"; b="$OUT/one/$3/$1/trajectory.csv"
  if cmp -s "$a" "$b"; then echo "PASS: $3/$1 over $2: trajectory.csv byte-identical to the in-process run ($(wc -l < "$a") lines)"
  else echo "FAIL: $3/$1 over $2: trajectory.csv differs"; cmp "$a" "$b" || true; fail=1; fi
done

for k in classic fd; do
  cap="$OUT/lockstep/cap-$k.log"
  "$ARMBUS_BIN" decode --bus $k "$cap" > "$OUT/decoded-$k.txt" 2> "$OUT/decode-$k.err"
  summary=$(tail -1 "$OUT/decode-$k.err")
  echo "armbus decode ($k): $summary"
  case $summary in *" 0 malformed"*) ;; *) echo "FAIL: malformed frames in the $k capture"; fail=1;; esac
  grep -q 'state J7' "$OUT/decoded-$k.txt" && grep -q 'cycle\[0\]' "$OUT/decoded-$k.txt" \
    || { echo "FAIL: the $k capture has no cyclic traffic"; fail=1; }
  "$ARMBUS_BIN" decode --bus $k --json "$cap" > "$OUT/armbus-$k.jsonl"
  "$VENV/bin/python" tests/vcan/dbc_check.py docs/armbus.dbc "$cap" "$OUT/armbus-$k.jsonl" || fail=1
done
# Drive-local damping (protocol §3.4): the damping codes of paper-sim2-fd-1khz and
# paper-sim2-classic-500hz (their demo bus.log, in candump -L format) through docs/armbus-local-damping.dbc.
for k in fd classic; do
  sc=paper-sim2-fd-1khz; [ $k = classic ] && sc=paper-sim2-classic-500hz
  "$ARMBUS_BIN" demo --scenario $sc --out "$OUT/damped" > /dev/null
  head -n 20000 "$OUT/damped/$sc/gauss/bus.log" > "$OUT/damped-$k.log"
  "$ARMBUS_BIN" decode --bus $k --local-damping --json "$OUT/damped-$k.log" > "$OUT/armbus-damped-$k.jsonl"
  "$VENV/bin/python" tests/vcan/dbc_check.py docs/armbus-local-damping.dbc "$OUT/damped-$k.log" "$OUT/armbus-damped-$k.jsonl" || fail=1
done
# The Damiao profile on vcan0: the third-party client's view against armbus' decoding of the same frames.
"$ARMBUS_BIN" decode --profile damiao "$OUT/lockstep/cap-damiao.log" > "$OUT/damiao-decoded.txt" 2> "$OUT/damiao-decode.err" || true
echo "armbus decode --profile damiao: $(tail -1 "$OUT/damiao-decode.err")"
python3 tests/vcan/damiao_compare.py "$OUT/lockstep/damiao-client.json" "$OUT/damiao-decoded.txt" \
  || { fail=1; tail -5 "$OUT/lockstep/damiao-client.err"; }
if grep -q "^5 rules, 5 passed, 0 failed" "$OUT/lockstep/conformance-damiao.txt"; then
  echo "PASS: damiao motor conformance on vcan0 (served motor 7: 5/5)"
else echo "FAIL: damiao motor conformance on vcan0"; cat "$OUT/lockstep/conformance-damiao.txt"; fail=1; fi
# The Damiao profile (docs/damiao.md): docs/damiao.dbc read by cantools against the golden vectors
# of the third-party client damiao-motor (neither is armbus' Rust code), and able to fail.
if "$VENV/bin/python" tests/vcan/damiao_dbc_check.py docs/damiao.dbc tests/data/damiao/golden.json > "$OUT/damiao-dbc.txt"; then
  echo "PASS: $(tail -1 "$OUT/damiao-dbc.txt")"
else echo "FAIL: $(tail -1 "$OUT/damiao-dbc.txt")"; fail=1; fi
sed 's/\( SG_ StateTorque_M5 : 35|12@0+ (\)[0-9.]*,/\10.00489,/' docs/damiao.dbc > "$OUT/damiao-mutant.dbc"
if "$VENV/bin/python" tests/vcan/damiao_dbc_check.py "$OUT/damiao-mutant.dbc" tests/data/damiao/golden.json > /dev/null; then
  echo "FAIL: damiao_dbc_check accepted a changed factor"; fail=1
else echo "PASS: damiao_dbc_check rejects a changed factor"; fi
# CiA 402 (issue 19): the third-party stack's steps (each PASS in inside.sh), and armbus decode
# --profile cia402 of the capture: every frame the stack and the drive sent decodes.
grep -E "^(PASS|FAIL)" "$OUT/openarm/cia402-client.err" | sed 's/^/  /'
if [ -s "$OUT/openarm/cap-cia402.log" ]; then
  drc=0; "$ARMBUS_BIN" decode --profile cia402 "$OUT/openarm/cap-cia402.log" > "$OUT/cia402-decoded.txt" 2> "$OUT/cia402-decode.err" || drc=$?
  echo "armbus decode --profile cia402: $(tail -1 "$OUT/cia402-decode.err")"
  if [ $drc = 0 ] && grep -q "TPDO1 node 5: OperationEnabled" "$OUT/cia402-decoded.txt" && grep -q "EMCY node 5: code 0x8130" "$OUT/cia402-decoded.txt"; then
    echo "PASS: the CiA 402 capture decodes (operation enabled in TPDO1, the heartbeat EMCY)"
  else echo "FAIL: the CiA 402 capture"; fail=1; fi
else echo "FAIL: no CiA 402 capture"; fail=1; fi
# Every SDO request in that capture answered by the drive as due, paired on the bus
# (tests/vcan/sdo_pairs.py): the client's retries (cia402_client.py) cannot hide a drive that
# does not answer. The check must be able to fail: the capture without the first answer to node 5.
if [ -s "$OUT/openarm/cap-cia402.log" ] && python3 tests/vcan/sdo_pairs.py "$OUT/openarm/cap-cia402.log" > "$OUT/sdo-pairs.txt" \
   && grep -q "^PASS: SDO node 5:" "$OUT/sdo-pairs.txt"; then
  sed 's/^/  /' "$OUT/sdo-pairs.txt"
  echo "PASS: every SDO request in the CiA 402 capture answered as due"
else echo "FAIL: SDO requests and answers in the CiA 402 capture"; cat "$OUT/sdo-pairs.txt" 2>/dev/null; fail=1; fi
sed '0,/ 585#/{/ 585#/d}' "$OUT/openarm/cap-cia402.log" > "$OUT/sdo-mutant.log" 2>/dev/null || true
if python3 tests/vcan/sdo_pairs.py "$OUT/sdo-mutant.log" 5 > /dev/null 2>&1; then
  echo "FAIL: sdo_pairs accepted a capture with an answer removed"; fail=1
else echo "PASS: sdo_pairs rejects a capture with an answer removed"; fi
if grep -q "^7 rules, 7 passed, 0 failed" "$OUT/openarm/conformance-cia402.txt"; then
  echo "PASS: cia402 drive conformance on vcan0 (served drive 3: 7/7)"
else echo "FAIL: cia402 drive conformance on vcan0"; cat "$OUT/openarm/conformance-cia402.txt"; fail=1; fi
# The checker must be able to fail: one signal changed must be caught.
sed '0,/"Counter":\([0-9]\)/s//"Counter":9\1/' "$OUT/armbus-fd.jsonl" > "$OUT/mutant.jsonl"
if "$VENV/bin/python" tests/vcan/dbc_check.py docs/armbus.dbc "$OUT/lockstep/cap-fd.log" "$OUT/mutant.jsonl" > /dev/null; then
  echo "FAIL: dbc_check accepted a changed signal"; fail=1
else echo "PASS: dbc_check rejects a changed signal"; fi

# Conformance on vcan0: the simulated drive passes every rule, the broken one fails exactly its own.
if grep -q "^8 rules, 8 passed, 0 failed" "$OUT/lockstep/conformance-none.txt" \
   && grep -q "^8 rules, 8 passed, 0 failed" "$OUT/lockstep/conformance-slow.txt" \
   && grep -q "^FAIL malformed-rejected" "$OUT/lockstep/conformance-accepts-bad-crc.txt" \
   && [ "$(grep -c '^FAIL' "$OUT/lockstep/conformance-accepts-bad-crc.txt")" = 1 ]; then
  echo "PASS: drive conformance on vcan0 (simulated drive 8/8, slow drive 8/8; accepts-bad-crc fails only malformed-rejected)"
else echo "FAIL: drive conformance on vcan0"; cat "$OUT/lockstep/conformance-"*.txt; fail=1; fi

R=$OUT/realtime
# cycle-jitter on the emulated CPU is a trend, shown but not judged (tests/vcan/inside.sh).
judged() { grep "^FAIL" "$1" | awk '$2 != "cycle-jitter" {print $2}' | tr '\n' ' ' | sed 's/ $//'; }
if grep -q "^9 rules, " "$R/conformance-master-none.txt" && [ -z "$(judged "$R/conformance-master-none.txt")" ] \
   && grep -q "^9 rules, " "$R/conformance-master-no-gain-check.txt" \
   && [ "$(judged "$R/conformance-master-no-gain-check.txt")" = "refuses-failing-gains" ]; then
  echo "PASS: master conformance on vcan0 (firmware master 8/8 judged rules; no-gain-check fails only refuses-failing-gains)"
  grep -A1 "^PASS safe-stop\|^PASS refuses" "$R/conformance-master-none.txt" | grep -v "^--" | sed 's/^/  /'
  grep -A1 "cycle-jitter" "$R/conformance-master-none.txt" | sed -n 2p | sed 's/^ */  cycle-jitter (emulated VM, a trend only): /'
else echo "FAIL: master conformance on vcan0"; cat "$R/conformance-master-"*; fail=1; fi

# Bus errors on vcan0: no non-finite torque ever; warnings ridden through and counted; bus-off
# detected within 2 cycles, the master stopped for it, every drive in safe state.
if python3 - "$R/faults-socketcan.json" <<'PY'
import json, sys
rows = json.load(open(sys.argv[1]))
assert len(rows) == 3, rows
base, warn, off = rows
assert all(r["non_finite"] == 0 for r in rows), rows
assert base["stop_reason"] is None and base["phase"] == "Operational" and base["error_frames"] == 0, base
assert warn["error_frames"] >= 100 and warn["stop_reason"] is None and warn["phase"] == "Operational", warn
assert off["bus_off_reports"] >= 1 and off["stop_reason"] == "BusOff", off
assert off["detected_after_cycles"] is not None and off["detected_after_cycles"] <= 2, off
assert off["drive_states"] == [["SafeState", 7]], off
PY
then echo "PASS: bus errors on vcan0 (baseline operational; warnings counted and ridden through; bus-off: stop within 2 cycles, 7 drives in safe state; 0 non-finite torques)"
  cp "$R/faults-socketcan.md" "$OUT/faults-socketcan.md"; sed -n '/^| fault/,$p' "$R/faults-socketcan.md"
  # The committed table is one such run; lockstep makes it repeatable up to where in a period the
  # kernel delivers an injected frame, so a difference is reported, not failed.
  if cmp -s "$R/faults-socketcan.md" docs/faults-socketcan.md; then echo "  (the same table as docs/faults-socketcan.md)"
  else echo "  (differs from docs/faults-socketcan.md:)"; diff docs/faults-socketcan.md "$R/faults-socketcan.md" | sed "s/^/    /" || true; fi
else echo "FAIL: bus errors on vcan0"; cat "$R/faults-socketcan.md" "$R/faults-socketcan.err" 2>/dev/null; fail=1; fi

cat "$OUT/realtime.txt" | tail -3
if [ $rrc = 0 ] && [ -s "$OUT/realtime/rt-stats.json" ]; then
  python3 - "$OUT/realtime/rt-stats.json" "$OUT/realtime/rt.control.json" "$OUT/realtime/rt/bus-fd-1khz/gauss/sim.json" <<'PY'
import json, math, sys
s = json.load(open(sys.argv[1])); c = json.load(open(sys.argv[2])); m = json.load(open(sys.argv[3]))["lockstep"]
for k in ("cycle_period_jitter_us", "reply_latency_us", "command_latency_us"):
    assert all(math.isfinite(v) for v in s[k].values()), k
# Every period of the run is a cycle (run or skipped as an overrun); the stop, if any, is one of
# the runtime's own reactions to lateness (an emulated CPU may not keep a 1 kHz cycle).
assert s["cycles"] + s["overruns"] > 0, s
stop = c["runtime"]["stop_reason"] or ""
assert stop == "" or stop.startswith(("MissingReply", "DriveFault", "EnableTimeout")), stop
print("real time (emulated VM, a trend only): cycles %d, overruns %d, missed %d, commanded %d, jitter p50/p99/max %.0f/%.0f/%.0f us, "
      "reply latency p50/p99/max %.0f/%.0f/%.0f us, command latency p50/p99/max %.0f/%.0f/%.0f us, end: %s %s" % (
      s["cycles"], s["overruns"], s["missed_cycles"], c["runtime"]["commanded_cycles"], *[s["cycle_period_jitter_us"][q] for q in ("p50", "p99", "max")],
      *[s["reply_latency_us"][q] for q in ("p50", "p99", "max")],
      *[s["command_latency_us"][q] for q in ("p50", "p99", "max")], s["phase"], s["stop_reason"]))
print("  simulator: SYNC handling p50 %.0f us, reply sending p50 %.0f us, one period of the arm p50 %.0f us; arm diverged: %s" % (
      m["sync_handling_us"]["p50"], m["reply_send_us"]["p50"], m["advance_us"]["p50"],
      "no" if m["diverged_at_s"] is None else "at %.3f s (%s)" % (m["diverged_at_s"], m["divergence"])))
PY
  [ $? = 0 ] || fail=1
else echo "FAIL: the real-time run gave no statistics (rc=$rrc)"; fail=1; fi
[ $fail = 0 ] && echo "vcan: all passed" || echo "vcan: FAILED"
exit $fail
