#!/usr/bin/env python3
"""Pairs every SDO request in a candump -L capture with the drive's answer (docs/cia402.md, SDO).

    sdo_pairs.py CAPTURE [NODE ...]      # default: every node with SDO requests (0x600 + node)

The CANopen client of tests/vcan/cia402_client.py asks a request again when its stack reports no
response (a listener thread that did not hand the answer over on the emulated VM). This check is
what keeps that retry from hiding a drive that does not answer: on the bus, every request the
client sent must be answered by the drive, with the answer of its kind and its object, before the
client's next different request:

* an upload request (0x40) by an upload response (0x4x, expedited) or an abort (0x80), a
  download request (0x2x) by a download response (0x60) or an abort, for the same index and
  sub-index;
* any other request byte (an unknown command) by an abort;
* a client's abort (0x80 from the client) needs no answer.

A request sent again identically while it is outstanding (the stack's own resend) is counted, not
failed; the drive must still have answered it once. Prints one line per node and exits 1 if a
request went unanswered or an answer did not match (2 for an unreadable capture).
"""
import re
import sys

LINE = re.compile(r"^\((\d+\.\d+)\)\s+\S+\s+([0-9A-Fa-f]{3})#([0-9A-Fa-f]*)\s*$")


def frames(path):
    """(time_s, can_id, payload) of every classic frame of a candump -L log."""
    out = []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            if not line.strip():
                continue
            m = LINE.match(line)
            if not m:
                # CAN FD (##) or remote frames are not SDO traffic; anything else is unreadable.
                if "##" in line or "#R" in line:
                    continue
                raise ValueError("%s:%d: not a candump -L line: %r" % (path, n, line.rstrip()))
            data = bytes.fromhex(m.group(3))
            out.append((float(m.group(1)), int(m.group(2), 16), data))
    return out


def address(p):
    return (p[1] | (p[2] << 8), p[3])


def answers(request, response):
    """`None` when `response` answers `request`, else why not."""
    if len(response) != 8:
        return "answer of %d bytes" % len(response)
    cs, rs = request[0], response[0]
    if rs == 0x80:
        # An abort answers any request; for a known command it names the request's object.
        if cs == 0x40 or (cs >> 5) == 1:
            if address(response) != address(request):
                return "abort for 0x%04X:%d" % address(response)
        return None
    if cs == 0x40:
        if rs >> 5 != 2 or rs & 0x03 != 0x03:
            return "0x%02X is not an expedited upload response" % rs
    elif cs >> 5 == 1:
        if rs != 0x60:
            return "0x%02X is not a download response" % rs
    else:
        return "0x%02X answers an unknown command (an abort was due)" % rs
    if address(response) != address(request):
        return "answer for 0x%04X:%d" % address(response)
    return None


def check(capture, nodes):
    """(lines, ok) for the nodes given (or every node with requests)."""
    fs = frames(capture)
    if not nodes:
        nodes = sorted({cid - 0x600 for _, cid, _ in fs if 0x601 <= cid <= 0x67F})
    lines, ok = [], True
    for node in nodes:
        req_id, resp_id = 0x600 + node, 0x580 + node
        pending = None  # [time, payload, answered, resends]
        requests = answered = resends = aborts_sent = 0
        slowest = 0.0
        aborts = []
        problems = []

        def close(p):
            if p is not None and not p[2]:
                problems.append("%.6f: request %s (0x%04X:%d) not answered" % (p[0], p[1].hex(), *address(p[1])))

        for t, cid, data in fs:
            if cid == req_id:
                if len(data) != 8:
                    problems.append("%.6f: request of %d bytes" % (t, len(data)))
                    continue
                if data[0] == 0x80:
                    aborts_sent += 1
                    close(pending)
                    pending = None
                    continue
                if pending is not None and data == pending[1]:
                    pending[3] += 1
                    resends += 1
                    continue
                close(pending)
                requests += 1
                pending = [t, data, False, 0]
            elif cid == resp_id:
                if pending is None:
                    problems.append("%.6f: answer %s with no request outstanding" % (t, data.hex()))
                    continue
                why = answers(pending[1], data)
                if why:
                    problems.append("%.6f: request %s: %s" % (t, pending[1].hex(), why))
                    continue
                if data[0] == 0x80:
                    aborts.append("0x%04X:%d 0x%08X" % (*address(data), int.from_bytes(data[4:8], "little")))
                if not pending[2]:
                    answered += 1
                    slowest = max(slowest, t - pending[0])
                pending[2] = True
                if pending[3] == 0:
                    pending = None
                else:
                    pending[3] -= 1
        close(pending)
        status = "PASS" if not problems else "FAIL"
        ok = ok and not problems
        lines.append(
            "%s: SDO node %d: %d requests, %d answered as due, %d problems; %d resent while outstanding; "
            "%d aborts from the drive%s, %d from the client; slowest answer %.1f ms"
            % (status, node, requests, answered, len(problems), resends, len(aborts),
               " (" + ", ".join(aborts) + ")" if aborts else "", aborts_sent, slowest * 1e3))
        lines.extend("  " + p for p in problems[:20])
    if not nodes:
        lines.append("FAIL: no SDO request in %s" % capture)
        ok = False
    return lines, ok


def main(argv):
    if len(argv) < 2:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    try:
        lines, ok = check(argv[1], [int(n) for n in argv[2:]])
    except (OSError, ValueError) as e:
        print("sdo_pairs: %s" % e, file=sys.stderr)
        return 2
    print("\n".join(lines))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
