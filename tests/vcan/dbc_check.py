#!/usr/bin/env python3
"""Independent decoding of a candump capture with docs/armbus.dbc (cantools), compared signal by
signal with armbus's own decoding (`armbus decode --json`, from the protocol crate).

usage: dbc_check.py DBC CAPTURE ARMBUS_JSONL

Every protocol frame of the capture must decode in both, to the same message name and the same
value of every signal (within 1e-9; the encodings are binary fractions, so they agree exactly).
Lockstep markers (29-bit identifiers, not in the DBC) are counted and skipped. Exit status 0 when
everything agrees, 1 otherwise.
"""
import json
import sys

import cantools


def frames(path):
    for k, line in enumerate(open(path), 1):
        parts = line.split()
        if len(parts) < 3:
            continue
        ident, _, rest = parts[2].partition("#")
        fd = rest.startswith("#")
        hexdata = rest[2:] if fd else rest
        yield k, int(ident, 16), len(ident) > 3, fd, bytes.fromhex(hexdata)


def main():
    dbc, capture, jsonl = sys.argv[1:4]
    db = cantools.database.load_file(dbc, strict=True)
    ours = {}
    for line in open(jsonl):
        r = json.loads(line)
        ours[r["line"]] = r
    checked = markers = signals = 0
    errors = []
    for k, ident, extended, fd, data in frames(capture):
        if extended:
            markers += 1
            continue
        msg = db.get_message_by_frame_id(ident)
        theirs = msg.decode(data, decode_choices=False, scaling=True)
        mine = ours.get(k)
        if mine is None:
            errors.append(f"line {k}: {ident:03X} decoded by cantools as {msg.name}, not by armbus")
            continue
        if mine["message"] != msg.name:
            errors.append(f"line {k}: armbus {mine['message']} vs DBC {msg.name}")
        for name, value in theirs.items():
            signals += 1
            a = mine["signals"].get(name)
            if a is None or abs(float(a) - float(value)) > 1e-9 * max(1.0, abs(float(value))):
                errors.append(f"line {k}: {msg.name}.{name}: armbus {a} vs DBC {value}")
        for name in mine["signals"]:
            if name not in theirs:
                errors.append(f"line {k}: {msg.name}.{name} decoded by armbus only")
        if msg.is_fd != fd and len(data) > 8:
            errors.append(f"line {k}: {msg.name}: FD flag {fd} vs DBC {msg.is_fd}")
        checked += 1
    for e in errors[:20]:
        print("MISMATCH", e)
    print(f"dbc_check: {checked} frames, {signals} signals agree"
          f"{'' if not errors else f'; {len(errors)} mismatches'}; {markers} lockstep markers skipped")
    if errors or checked == 0:
        sys.exit(1)


if __name__ == "__main__":
    main()
