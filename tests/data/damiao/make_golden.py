#!/usr/bin/env python3
"""Golden vectors of the Damiao MIT frames, computed by a Damiao client nobody here wrote:
`damiao-motor` 1.0.6 from PyPI (python-can based, MIT licence), its `encode_cmd_msg`,
`decode_sensor_feedback`, `float_to_uint` and `uint_to_float`, with armbus' ranges of each motor type
(docs/damiao.md §2) given to it. Floats are stored as their IEEE-754 bits (exact).

    python3 -m venv /tmp/dm && /tmp/dm/bin/pip install damiao-motor==1.0.6
    /tmp/dm/bin/python tests/data/damiao/make_golden.py > tests/data/damiao/golden.json
"""
import json
import random
import struct
import types

from damiao_motor.core import motor as dm

# armbus' table (protocol/src/damiao/motor.rs): name, P_MAX, V_MAX, T_MAX.
TYPES = [
    ("DM3507", 12.5, 50, 5), ("DM4310", 12.5, 30, 10), ("DM4310_48V", 12.5, 50, 10),
    ("DM4340", 12.5, 10, 28), ("DM4340_48V", 12.5, 10, 28), ("DM6006", 12.5, 45, 20),
    ("DM8006", 12.5, 45, 40), ("DM8009", 12.5, 45, 54), ("DM10010L", 12.5, 25, 200),
    ("DM10010", 12.5, 20, 200),
]


def bits(x):
    return struct.unpack("<Q", struct.pack("<d", float(x)))[0]


def motor(p, v, t):
    return types.SimpleNamespace(_p_min=-p, _p_max=p, _v_min=-v, _v_max=v, _t_min=-t, _t_max=t, state=None)


rng = random.Random(20261215)
out = {"source": "damiao-motor 1.0.6 (PyPI), damiao_motor.core.motor", "commands": [], "feedback": []}
for name, p, v, t in TYPES:
    m = motor(p, v, t)
    cases = [(0.0, 0.0, 0.0, 0.0, 0.0), (p, v, t, 500.0, 5.0), (-p, -v, -t, 0.0, 0.0),
             (2 * p, -2 * v, 3 * t, 600.0, -1.0)]
    for _ in range(40):
        cases.append((rng.uniform(-1.1 * p, 1.1 * p), rng.uniform(-1.1 * v, 1.1 * v), rng.uniform(-1.1 * t, 1.1 * t),
                      rng.uniform(0, 50.0), rng.uniform(0, 5.5)))
    for pos, vel, torq, kp, kd in cases:
        data = dm.DaMiaoMotor.encode_cmd_msg(m, pos, vel, torq, kp, kd)
        out["commands"].append({"type": name, "position": bits(pos), "velocity": bits(vel), "torque": bits(torq),
                                "kp": bits(kp), "kd": bits(kd), "bytes": list(data)})
    for _ in range(20):
        data = bytes(rng.randrange(256) for _ in range(8))
        d = dm.DaMiaoMotor.decode_sensor_feedback(m, data, arbitration_id=0x11)
        out["feedback"].append({"type": name, "bytes": list(data), "status": d["status_code"], "id": d["can_id"],
                                "position": bits(d["pos"]), "velocity": bits(d["vel"]), "torque": bits(d["torq"]),
                                "t_mos": int(d["t_mos"]), "t_rotor": int(d["t_rotor"])})
json.dump(out, __import__("sys").stdout, indent=None, separators=(",", ":"))
print()
