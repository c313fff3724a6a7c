#!/usr/bin/env python3
"""A CANopen stack nobody here wrote (canopen 2.3.0 from PyPI, its CiA 402 helper BaseNode402, on
python-can) against armbus' simulated CiA 402 drive (`armbus conformance --profile cia402 --bus IFACE
--serve S --node N`), with armbus' EDS (`armbus eds`, docs/armbus-cia402.eds):

  1. reset the node by NMT and wait for its boot-up;
  2. read the device type, rated torque and supported modes by SDO; write the max torque and read it
     back; a write to the read-only statusword must be aborted (0x06010002);
  3. set the producer heartbeat and receive heartbeats;
  4. map the PDOs by SDO (the stack's own PDO configuration): RPDO1 controlword + target torque
     (event-driven), TPDO1 statusword + torque actual + mode display and TPDO2 position + velocity
     (every SYNC), and a new TPDO3 that was off: error code + torque actual; read the mapping back;
  5. start SYNC, NMT start, modes of operation = CST (checked through 0x6502), walk the 402 state
     machine to operation enabled;
  6. command 200 per mille of the rated torque by RPDO1 and see the drive apply it: torque actual
     200 in TPDO1 and TPDO3, the served shaft (1 kg.m^2, 0.5 N.m.s/rad) speeding up in TPDO2;
  7. watch a heartbeat that stops: the drive's EMCY 0x8130 and fault; fault reset; switch on disabled.

Prints what it saw as JSON, and a PASS/FAIL line per step; exit 1 on a failure.
Usage: cia402_client.py IFACE EDS NODE"""
import json
import math
import sys
import time

import canopen
from canopen.profiles.p402 import BaseNode402

iface, eds, node_id = sys.argv[1], sys.argv[2], int(sys.argv[3])
# An emulated CPU is slow: generous timeouts everywhere.
for k in ("TIMEOUT_RESET_FAULT", "TIMEOUT_SWITCH_OP_MODE", "TIMEOUT_SWITCH_STATE_FINAL",
          "TIMEOUT_SWITCH_STATE_SINGLE", "TIMEOUT_CHECK_TPDO"):
    setattr(BaseNode402, k, 10.0)
INC_PER_RAD = 2**20 / (2 * math.pi)

net = canopen.Network()
net.connect(interface="socketcan", channel=iface)
node = BaseNode402(node_id, eds)
node.sdo.RESPONSE_TIMEOUT = 5.0
net.add_node(node)
out = {}
results = []


def check(name, ok, detail=""):
    results.append((name, bool(ok), detail))


def sdo_again(var, action, tries=3):
    """`action(var)` (an SDO upload or download), asked again when the stack saw no response. In
    CI runs on the emulated VM the stack reported "No SDO response received" for a read of 0x603F
    (the capture has the drive's answer 1.1 ms after the request: the stack's listener thread did
    not hand it over within 5 s) and once for a write of 0x1016:1. The drive's answers are checked
    on the bus, not by this retry: tests/vcan/sdo_pairs.py (run from run.sh) pairs every request in
    the capture with the drive's answer of its kind and object. Every retry is reported on stderr. An
    abort (`SdoAbortedError`, not a `SdoCommunicationError`) is an answer and is not asked again."""
    for k in range(tries):
        try:
            return action(var)
        except canopen.SdoCommunicationError:
            if k + 1 == tries:
                raise
            print("cia402 client: no SDO response seen for 0x%04X:%d (try %d of %d), asked again"
                  % (var.od.index, var.od.subindex, k + 1, tries), file=sys.stderr)


def read_again(var):
    """`var.raw`, through `sdo_again`."""
    return sdo_again(var, lambda v: v.raw)


def write_again(var, value):
    """`var.raw = value` (an idempotent download), through `sdo_again`."""
    def write(v):
        v.raw = value
    sdo_again(var, write)


def wait_state(want, timeout=10.0):
    """The 402 state once it is `want`, or the last one seen after `timeout` s: the statusword comes
    in TPDO1 at every SYNC, and the stack updates its copy after it wakes the waiting thread."""
    end = time.time() + timeout
    while True:
        node.check_statusword()
        time.sleep(0.05)
        s = node.state
        if s == want or time.time() > end:
            return s


try:
    # 1. NMT reset node, boot-up.
    node.nmt.state = "RESET"
    node.nmt.wait_for_bootup(timeout=20)
    check("boot-up after NMT reset node", True)

    # 2. SDO.
    out["device_type"] = read_again(node.sdo[0x1000])
    out["rated_torque_mnm"] = read_again(node.sdo[0x6076])
    out["supported_modes"] = read_again(node.sdo[0x6502])
    check("device type: profile 402", out["device_type"] & 0xFFFF == 402, hex(out["device_type"]))
    check("supported modes include CST", out["supported_modes"] & 0x200, hex(out["supported_modes"]))
    write_again(node.sdo[0x6072], 500)
    out["max_torque_permille"] = read_again(node.sdo[0x6072])
    check("max torque written and read back", out["max_torque_permille"] == 500, out["max_torque_permille"])
    try:
        node.sdo[0x6041].raw = 0
        out["read_only_abort"] = None
    except canopen.SdoAbortedError as e:
        out["read_only_abort"] = e.code
    check("write to the statusword aborted 0x06010002", out["read_only_abort"] == 0x06010002, out["read_only_abort"])

    # 3. Heartbeat.
    write_again(node.sdo[0x1017], 100)
    out["heartbeat_state"] = node.nmt.wait_for_heartbeat(timeout=20)
    check("heartbeat received", out["heartbeat_state"] == "PRE-OPERATIONAL", out["heartbeat_state"])

    # 4. PDO mapping by SDO.
    node.tpdo.read()
    node.rpdo.read()
    r1 = node.rpdo[1]
    r1.clear()
    r1.add_variable(0x6040)
    r1.add_variable(0x6071)
    r1.trans_type = 255
    r1.enabled = True
    t1 = node.tpdo[1]
    t1.clear()
    for i in (0x6041, 0x6077, 0x6061):
        t1.add_variable(i)
    t1.trans_type = 1
    t1.enabled = True
    t2 = node.tpdo[2]
    t2.clear()
    t2.add_variable(0x6064)
    t2.add_variable(0x606C)
    t2.trans_type = 1
    t2.enabled = True
    t3 = node.tpdo[3]
    t3.clear()
    t3.add_variable(0x603F)
    t3.add_variable(0x6077)
    t3.cob_id = 0x380 + node_id
    t3.trans_type = 1
    t3.enabled = True
    node.rpdo.save()
    node.tpdo.save()
    node.tpdo.read()
    node.rpdo.read()
    out["mapping"] = {
        "rpdo1": [v.index for v in node.rpdo[1]],
        "tpdo1": [v.index for v in node.tpdo[1]],
        "tpdo2": [v.index for v in node.tpdo[2]],
        "tpdo3": [v.index for v in node.tpdo[3]],
    }
    check("PDO mapping read back as written", out["mapping"] == {
        "rpdo1": [0x6040, 0x6071], "tpdo1": [0x6041, 0x6077, 0x6061], "tpdo2": [0x6064, 0x606C],
        "tpdo3": [0x603F, 0x6077]}, out["mapping"])
    check("TPDO3 enabled on 0x%03X" % (0x380 + node_id), node.tpdo[3].enabled and node.tpdo[3].cob_id == 0x380 + node_id)

    # 5. SYNC, NMT start, CST, operation enabled.
    node.setup_402_state_machine(read_pdos=False)
    net.sync.start(0.02)
    node.nmt.state = "OPERATIONAL"
    time.sleep(0.5)
    node.op_mode = "CYCLIC SYNCHRONOUS TORQUE"
    out["op_mode"] = node.op_mode
    check("modes of operation display: CST", out["op_mode"] == "CYCLIC SYNCHRONOUS TORQUE", out["op_mode"])
    node.state = "OPERATION ENABLED"
    out["state"] = node.state
    check("402 state machine walked to operation enabled", out["state"] == "OPERATION ENABLED", out["state"])

    # 6. A torque, applied.
    node.rpdo[1][0x6071].raw = 200
    node.rpdo[1].transmit()
    v0 = None
    samples = []
    t0 = time.time()
    while time.time() - t0 < 3.0:
        node.tpdo[2].wait_for_reception(timeout=5)
        v = node.tpdo[2][0x606C].raw / INC_PER_RAD
        v0 = v if v0 is None else v0
        samples.append({"t": round(time.time() - t0, 3), "torque_permille": node.tpdo[1][0x6077].raw,
                        "tpdo3_torque_permille": node.tpdo[3][0x6077].raw,
                        "velocity_rad_s": round(v, 5), "position_rad": round(node.tpdo[2][0x6064].raw / INC_PER_RAD, 5)})
    out["samples"] = samples
    last = samples[-1]
    check("torque actual 200 per mille (TPDO1)", last["torque_permille"] == 200, last)
    check("torque actual 200 per mille (TPDO3)", last["tpdo3_torque_permille"] == 200, last)
    # 2 N.m on 1 kg.m^2 with 0.5 N.m.s/rad: the shaft speeds up towards 4 rad/s.
    check("the shaft speeds up under the torque", last["velocity_rad_s"] > v0 + 0.05 and last["position_rad"] > 0, (v0, last))
    # As the shaft's model says, v(t) = 4 (1 - e^(-t/2)) rad/s; the served drive's clock may fall
    # behind the wall clock on a slow machine (never ahead), so only a generous lower bound.
    model = 4.0 * (1.0 - math.exp(-last["t"] / 2.0))
    out["velocity_model_rad_s"] = model
    check("the speed follows the shaft's model (0.5..1.05 of it)", 0.5 * model <= last["velocity_rad_s"] <= 1.05 * model,
          (last["velocity_rad_s"], model))
    node.rpdo[1][0x6071].raw = 0
    node.rpdo[1].transmit()

    # 7. A heartbeat that stops: EMCY 0x8130 and fault, then fault reset.
    write_again(node.sdo[0x1016][1], (0x7F << 16) | 300)
    net.send_message(0x77F, [0x05])
    emcy = node.emcy.wait(0x8130, timeout=30)
    out["emcy"] = None if emcy is None else {"code": emcy.code, "register": emcy.register}
    check("EMCY 0x8130 for the missing heartbeat", emcy is not None and emcy.code == 0x8130, out["emcy"])
    out["fault_state"] = wait_state("FAULT")
    check("the drive is in fault", out["fault_state"] == "FAULT", out["fault_state"])
    write_again(node.sdo[0x1016][1], 0)
    node.controlword = 0x80
    out["after_reset"] = wait_state("SWITCH ON DISABLED")
    check("fault reset: switch on disabled", out["after_reset"] == "SWITCH ON DISABLED", out["after_reset"])
    out["error_code_after_reset"] = read_again(node.sdo[0x603F])
finally:
    try:
        net.sync.stop()
        node.nmt.state = "PRE-OPERATIONAL"
    except Exception:
        pass
    net.disconnect()

json.dump(out, sys.stdout)
print()
fail = 0
for name, ok, detail in results:
    print(("PASS" if ok else "FAIL") + ": cia402 client: " + name + ("" if ok else " (%s)" % (detail,)), file=sys.stderr)
    fail |= not ok
print("cia402 client: %d checks, %d failed" % (len(results), sum(not r[1] for r in results)), file=sys.stderr)
sys.exit(1 if fail or len(results) < 17 else 0)
