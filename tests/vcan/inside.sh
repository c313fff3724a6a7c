#!/bin/bash
# Runs where vcan0 (classic, MTU 16) and vcanfd0 (FD, MTU 72) exist (tools/vcan.sh run): natively
# or inside the VM. Writes everything into $VMOUT. Part `lockstep`, `realtime` or `openarm`.
set -u
B=${ARMBUS_BIN:?ARMBUS_BIN must name the armbus binary}
O=${VMOUT:?}
fail=0
pair() { # iface fdflag scenario law outdir [sim args] -- two programs in lockstep
  local iface=$1 fd=$2 sc=$3 law=$4 out=$5; shift 5
  chrt -b 0 "$B" sim --bus "$iface" $fd --scenario "$sc" --law "$law" --out "$out" "$@" 2> "$out.sim.err" &
  local sp=$!
  chrt -b 0 "$B" control --bus "$iface" $fd --scenario "$sc" --law "$law" --out "$out" > "$out.control.json" 2> "$out.control.err"
  local crc=$?
  wait $sp; local src=$?
  echo "$sc/$law on $iface: control rc=$crc sim rc=$src ($(tail -1 "$out.sim.err"))"
  [ $crc = 0 ] && [ $src = 0 ] || { cat "$out.sim.err" "$out.control.err"; fail=1; }
}
[ $# -gt 0 ] || { echo "usage: inside.sh lockstep|realtime|openarm|cia402 ..." >&2; exit 2; }
for part in "$@"; do
case $part in
  lockstep)
    ip -details link show vcan0 | head -1; ip -details link show vcanfd0 | head -1
    # The whole paper-sim2 (5 s at 10 kHz), once per interface.
    pair vcanfd0 --fd paper-sim2 gauss "$O/two-fd"
    pair vcan0 "" paper-sim2 min-accel "$O/two-classic"
    # Drive-local damping (issue 17): the paper's gains at 1 kHz on CAN FD, 5 s.
    pair vcanfd0 --fd paper-sim2-fd-1khz gauss "$O/two-fd-damped"
    # Captures of both bus kinds with can-utils' candump, 1 s of each bus-rate scenario.
    for k in classic fd; do
      if [ $k = classic ]; then iface=vcan0; fd=""; sc=bus-classic-500hz; else iface=vcanfd0; fd=--fd; sc=bus-fd-1khz; fi
      candump -L "$iface" > "/tmp/cap-$k.log" & cd_pid=$!
      sleep 0.5
      pair $iface "$fd" $sc gauss "$O/cap-$k" --duration-s 1
      sleep 0.5; kill $cd_pid; wait $cd_pid 2>/dev/null
      cp "/tmp/cap-$k.log" "$O/cap-$k.log"
      echo "candump: $(wc -l < "$O/cap-$k.log") frames on $iface"
    done
    # The Damiao profile (issue 18): the simulated OpenArm motors on vcan0, and a Damiao client
    # nobody here wrote (damiao-motor from PyPI, python-can) finding, reading, enabling and moving
    # them; candump captures the frames for armbus decode --profile damiao (compared in run.sh).
    candump -L vcan0 > /tmp/cap-damiao.log & cd_pid=$!
    "$B" conformance --profile damiao --bus vcan0 --serve 300 & sp=$!
    sleep 1
    timeout 240 "${ARMBUS_DAMIAO_PY:?}" tests/vcan/damiao_client.py vcan0 > "$O/damiao-client.json" 2> "$O/damiao-client.err"
    echo "damiao client on vcan0: rc=$? ($(wc -c < "$O/damiao-client.json") bytes of JSON)"
    # The bench-safe checks of one motor (J7) against the same served motors.
    "$B" conformance --profile damiao --bus vcan0 --role drive --node 7 --deadline-us 20000 > "$O/conformance-damiao.txt"
    echo "conformance vs damiao motor 7: rc=$? $(tail -1 "$O/conformance-damiao.txt")"
    sleep 0.5; kill $sp $cd_pid 2>/dev/null; wait $sp $cd_pid 2>/dev/null
    cp /tmp/cap-damiao.log "$O/cap-damiao.log"
    # The drive conformance suite on vcan0 against the simulated drive, a slow but correct one
    # (answers 6 ms late: must pass) and a broken one (which must fail). Reply deadline 20 ms: an
    # emulated CPU is far from real time (outliers of several ms).
    for q in none slow accepts-bad-crc; do
      "$B" conformance --bus vcan0 --serve 20 --node 3 --quirk $q & sp=$!
      sleep 0.5
      "$B" conformance --bus vcan0 --role drive --node 3 --deadline-us 20000 > "$O/conformance-$q.txt"
      echo "conformance vs drive ($q): rc=$? $(tail -1 "$O/conformance-$q.txt")"
      kill $sp 2>/dev/null; wait $sp 2>/dev/null
    done
    ;;
  realtime)
    # The master conformance suite on vcan0: the firmware master (armbus control in real time,
    # 100 Hz, a fresh process per session) conforms, and a broken one fails exactly its rule.
    # Jitter budget 8 ms: an emulated CPU (p99 measured 0.7-3.2 ms, outliers near a period, and
    # 10.1 ms in one CI run while the other VM ran beside it). The emulated CPU's timing is a
    # trend, not a claim: cycle-jitter is reported here but not judged (tests/vcan/run.sh; the
    # rule itself is judged on the virtual clock in tests/conformance/master.rs, where the broken
    # masters slow-clock and jitters fail it). An emulated CPU stalls for tens of ms now and then,
    # and a master rightly stops when replies are two periods late: a result other than the
    # expected one is run again, up to three times in all (each shown).
    # The checked master runs the safe stop (SS1) that §6.5's rules judge, as the in-process
    # checker pins it: a brakeless arm's default policy is the hold (SS2, docs/runtime.md).
    SS1=$O/bus-classic-100hz-ss1.toml
    { cat "$(dirname "$0")/../../host-sim/scenarios/bus-classic-100hz.toml"
      printf '\n[stop]\nmissing_reply = "SS1"\nlimit = "SS1"\ndrive_fault = "SS1"\nlaw = "SS1"\n'; } > "$SS1"
    for q in none no-gain-check; do
      if [ $q = none ]; then want=""; else want="refuses-failing-gains"; fi
      for attempt in 1 2 3; do
        "$B" conformance --bus vcan0 --role master --jitter-us 8000 \
          --master-cmd "$B control --bus vcan0 --scenario $SS1 --realtime --duration-s 120 --quirk $q" \
          > "$O/conformance-master-$q.txt" 2> "$O/conformance-master-$q.err"
        echo "conformance vs master ($q), attempt $attempt: rc=$? $(tail -1 "$O/conformance-master-$q.txt")"
        failed=$(grep "^FAIL" "$O/conformance-master-$q.txt" | awk '$2 != "cycle-jitter" {print $2}' | tr '\n' ' ' | sed 's/ $//')
        [ "$(tail -1 "$O/conformance-master-$q.txt" | cut -c1-8)" = "9 rules," ] && [ "$failed" = "$want" ] && break
        grep -A1 "^FAIL" "$O/conformance-master-$q.txt"
      done
    done
    # Error frames and bus-off on vcan0: an injector socket writes the error frames a controller
    # would report, into the whole system running in real time (docs/faults-socketcan.md).
    "$B" faults --socketcan vcan0 --out "$O/faults-socketcan.md" --json > "$O/faults-socketcan.json" \
      2> "$O/faults-socketcan.err"
    echo "bus errors on vcan0: rc=$? $(tail -1 "$O/faults-socketcan.err")"
    # bus-fd-1khz in real time for ${RT_SECONDS:-60} s: the simulator SYNC-driven, the controller on
    # its clock with real-time priority (as a Linux controller would run).
    s=${RT_SECONDS:-60}
    chrt -f 30 "$B" sim --bus vcanfd0 --fd --scenario bus-fd-1khz --law gauss --realtime --duration-s "$s" \
      --out "$O/rt" 2> "$O/rt.sim.err" &
    sp=$!
    sleep 0.5
    chrt -f 30 "$B" control --bus vcanfd0 --fd --scenario bus-fd-1khz --law gauss --realtime --duration-s "$s" \
      --stats "$O/rt-stats.json" --out "$O/rt" > "$O/rt.control.json" 2> "$O/rt.control.err" || fail=1
    wait $sp || fail=1
    cat "$O/rt.sim.err" "$O/rt.control.err"
    ;;
  openarm)
    # The OpenArm on Damiao motors (issue 18): the whole 5 s push on each bus, the simulator
    # playing the bus's timing, the controller the firmware's Damiao master. Its own VM, after the
    # other two: its CPU load would otherwise fall on the real-time part's timing checks.
    pair vcanfd0 --fd openarm-fd gauss "$O/two-openarm-fd"
    pair vcan0 "" openarm-classic min-accel "$O/two-openarm-classic"
    ;;
  cia402)
    # CiA 402 over CANopen (issue 19): a CANopen stack nobody here wrote (canopen from PyPI, its
    # CiA 402 helper, python-can) loads armbus' EDS and brings the simulated drive (node 5) up by
    # SDO, PDO mapping, NMT and the 402 state machine, commands a torque the drive applies, and
    # sees the EMCY of a heartbeat that stops (tests/vcan/cia402_client.py); candump captures it.
    candump -L vcan0 > /tmp/cap-cia402.log & cd_pid=$!
    "$B" conformance --profile cia402 --bus vcan0 --serve 300 --node 5 & sp=$!
    sleep 1
    timeout 240 "${ARMBUS_CANOPEN_PY:?}" tests/vcan/cia402_client.py vcan0 docs/armbus-cia402.eds 5 \
      > "$O/cia402-client.json" 2> "$O/cia402-client.err"
    crc=$?
    echo "cia402 client on vcan0: rc=$crc ($(tail -1 "$O/cia402-client.err"))"
    [ $crc = 0 ] || { tail -30 "$O/cia402-client.err"; fail=1; }
    # The bench-safe checks of one drive (`--role drive`) against a second served drive (node 3).
    "$B" conformance --profile cia402 --bus vcan0 --serve 120 --node 3 & sp3=$!
    sleep 1
    "$B" conformance --profile cia402 --bus vcan0 --role drive --node 3 --deadline-us 20000 > "$O/conformance-cia402.txt"
    echo "conformance vs cia402 drive 3: rc=$? $(tail -1 "$O/conformance-cia402.txt")"
    kill $sp3 2>/dev/null; wait $sp3 2>/dev/null
    sleep 0.5; kill $sp $cd_pid 2>/dev/null; wait $sp $cd_pid 2>/dev/null
    cp /tmp/cap-cia402.log "$O/cap-cia402.log"
    # armbus' own CiA 402 master against the simulated drives as two programs: the whole 5 s of
    # cia402-classic (Eq 20), the simulator playing the classic bus's timing (compared in run.sh).
    pair vcan0 "" cia402-classic gauss "$O/two-cia402"
    # The damping path (CSV with the torque offset): the paper's gains at 256 Hz, Eq 19.
    pair vcan0 "" cia402-classic-damped min-accel "$O/two-cia402-damped"
    ;;
  *) echo "usage: inside.sh lockstep|realtime|openarm|cia402 ..." >&2; exit 2;;
esac
done
exit $fail
