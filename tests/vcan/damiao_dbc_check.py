#!/usr/bin/env python3
"""docs/damiao.dbc read by cantools against the golden vectors of damiao-motor 1.0.6
(tests/data/damiao/golden.json): every state reply of a type on the OpenArm bus decodes with the DBC
to damiao-motor's own values (within 1e-9 of the range), and every MIT command to a value at or
below the commanded one by less than one step (the encoding truncates), clamped to the range.
Neither side is armbus' Rust code.  Usage: damiao_dbc_check.py DBC GOLDEN"""
import json
import struct
import sys

import cantools

db = cantools.database.load_file(sys.argv[1])
golden = json.load(open(sys.argv[2]))
# The OpenArm bus: motor k of this type (docs/damiao.md §1).
motor = {"DM8009": 1, "DM4340": 3, "DM4310": 5}
ranges = {"DM8009": (12.5, 45, 54), "DM4340": (12.5, 10, 28), "DM4310": (12.5, 30, 10)}


def f(bits):
    return struct.unpack("<d", struct.pack("<Q", bits))[0]


checked = bad = 0
for c in golden["feedback"]:
    k = motor.get(c["type"])
    if k is None:
        continue
    d = db.get_message_by_name(f"State_M{k}").decode(bytes(c["bytes"]), decode_choices=False)
    p, v, t = ranges[c["type"]]
    for sig, key, span in (("StatePosition", "position", 2 * p), ("StateVelocity", "velocity", 2 * v),
                           ("StateTorque", "torque", 2 * t)):
        checked += 1
        if abs(d[f"{sig}_M{k}"] - f(c[key])) > 1e-9 * span:
            bad += 1
            print(f"FAIL state {c['type']} {sig}: dbc {d[f'{sig}_M{k}']} damiao-motor {f(c[key])}")
    for sig, key in (("Status", "status"), ("IdNibble", "id"), ("TempMos", "t_mos"), ("TempRotor", "t_rotor")):
        checked += 1
        if d[f"{sig}_M{k}"] != c[key]:
            bad += 1
            print(f"FAIL state {c['type']} {sig}: dbc {d[f'{sig}_M{k}']} damiao-motor {c[key]}")
for c in golden["commands"]:
    k = motor.get(c["type"])
    if k is None:
        continue
    d = db.get_message_by_name(f"MitCommand_M{k}").decode(bytes(c["bytes"]), decode_choices=False)
    p, v, t = ranges[c["type"]]
    for sig, key, lo, hi, bits in (("Position", "position", -p, p, 16), ("Velocity", "velocity", -v, v, 12),
                                   ("Kp", "kp", 0, 500, 12), ("Kd", "kd", 0, 5, 12), ("Torque", "torque", -t, t, 12)):
        checked += 1
        x = min(max(f(c[key]), lo), hi)
        step = (hi - lo) / ((1 << bits) - 1)
        got = d[f"{sig}_M{k}"]
        if not (got <= x + 1e-9 * (hi - lo) and x - got < step * (1 + 1e-9)):
            bad += 1
            print(f"FAIL command {c['type']} {sig}: dbc {got} for {x} (step {step})")
print(f"damiao dbc_check: {checked} signals, {bad} disagree")
sys.exit(1 if bad or checked == 0 else 0)
