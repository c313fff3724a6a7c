#!/usr/bin/env python3
"""A Damiao client nobody here wrote (damiao-motor 1.0.6 from PyPI, on python-can) against armbus'
simulated OpenArm motors (`armbus conformance --profile damiao --bus IFACE --serve S`): it finds the
eight motors by their registers, checks their MIT scales and mode, enables motor 5 (J5, DM4310),
moves it with MIT commands (kp 4, kd 0.4, to 0.5 rad), disables it, and prints what it decoded as
JSON (run.sh compares it with `armbus decode --profile damiao` of a capture of the same frames).
Usage: damiao_client.py IFACE"""
import json
import sys
import time

from damiao_motor.core.controller import DaMiaoController

iface = sys.argv[1]
types = {1: "8009", 2: "8009", 3: "4340", 4: "4340", 5: "4310", 6: "4310", 7: "4310", 8: "4310"}
ctl = DaMiaoController(channel=iface, bustype="socketcan")
motors = {k: ctl.add_motor(k, 0x10 + k, t) for k, t in types.items()}
out = {"registers": {}, "steps": []}
for k, m in motors.items():
    # MST_ID, ESC_ID, CTRL_MODE, PMAX, VMAX, TMAX (an emulated CPU is slow: a generous timeout).
    out["registers"][k] = {rid: m.get_register(rid, timeout=20.0) for rid in (7, 8, 10, 21, 22, 23)}
m = motors[5]
m.ensure_control_mode("MIT")
m.enable()
time.sleep(0.5)
out["enabled_status"] = m.get_states().get("status")
t0 = time.time()
while time.time() - t0 < 4.0:
    m.send_cmd_mit(target_position=0.5, target_velocity=0.0, stiffness=4.0, damping=0.4, feedforward_torque=0.0)
    time.sleep(0.01)
    s = m.get_states()
    out["steps"].append(s.get("pos"))
out["moving"] = m.get_states()
m.disable()
time.sleep(1.0)
out["final"] = m.get_states()
# No ctl.shutdown(): it would disable every motor again after its reader has stopped, and the last
# reply on 0x15 in the capture must be the one "final" holds.
json.dump(out, sys.stdout, default=str)
print()
sys.stdout.flush()
