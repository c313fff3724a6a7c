#!/usr/bin/env python3
"""The third-party client's view (damiao_client.py's JSON) against armbus' own: the registers it
read are the simulated motors' (send and reply ids, MIT mode, the armbus table's ranges), motor 5
moved towards 0.5 rad under its MIT commands, and its last decoded reply equals
`armbus decode --profile damiao` of the last frame on 0x015 in the capture (to the decoder's 4
printed decimals). Usage: damiao_compare.py CLIENT_JSON DECODED_TXT"""
import json
import re
import sys

c = json.load(open(sys.argv[1]))
lines = [l for l in open(sys.argv[2]) if " 015 state M5 " in l]
ok = True


def check(what, cond):
    global ok
    print(("PASS" if cond else "FAIL") + ": damiao client: " + what)
    ok &= bool(cond)


ranges = {1: (45, 54), 2: (45, 54), 3: (10, 28), 4: (10, 28), 5: (30, 10), 6: (30, 10), 7: (30, 10), 8: (30, 10)}
regs = c["registers"]
found = all(int(regs[str(k)]["7"]) == 0x10 + k and int(regs[str(k)]["8"]) == k and int(regs[str(k)]["10"]) == 1
            and float(regs[str(k)]["21"]) == 12.5 and float(regs[str(k)]["22"]) == v and float(regs[str(k)]["23"]) == t
            for k, (v, t) in ranges.items())
check("found 8 motors by their registers (MST_ID, ESC_ID, CTRL_MODE = MIT, PMAX/VMAX/TMAX as armbus' table)", found)
check(f"motor 5 enabled (status {c.get('enabled_status')})", c.get("enabled_status") == "ENABLED")
steps = [p for p in c["steps"] if isinstance(p, float)]
moved = c["moving"].get("pos", 0.0)
check(f"motor 5 moved towards 0.5 rad under MIT commands (from {steps[0] if steps else None} to {moved})",
      steps and moved > steps[0] + 0.05 and moved < 0.6)
final = c["final"]
m = re.search(r"state M5 DM4310: (\w+), p (\S+) rad, v (\S+) rad/s, τ (\S+) N·m, MOS (\d+) °C, rotor (\d+)", lines[-1]) if lines else None
same = bool(m) and final.get("status") == "DISABLED" and m.group(1) == "Disabled" \
    and abs(float(m.group(2)) - final["pos"]) < 6e-5 and abs(float(m.group(3)) - final["vel"]) < 6e-5 \
    and abs(float(m.group(4)) - final["torq"]) < 6e-5 and int(m.group(5)) == int(final["t_mos"])
check(f"its last reply decoded as armbus decodes it ({lines[-1].strip() if lines else 'no frame'} vs {final})", same)
sys.exit(0 if ok else 1)
