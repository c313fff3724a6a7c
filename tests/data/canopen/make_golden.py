"""Golden CANopen frames from the PyPI `canopen` package (not armbus code), for
tests/tests/canopen.rs: python3 -m venv v && v/bin/pip install canopen==2.3.0 python-can &&
v/bin/python tests/data/canopen/make_golden.py > tests/data/canopen/golden.json

A client (canopen.RemoteNode) and a server (canopen.LocalNode) on one python-can virtual channel;
every frame on the channel is recorded with what made it."""
import json
import time

import can
import canopen

CHANNEL = "armbus-golden"
frames = []


class Recorder(can.Listener):
    def __init__(self):
        self.tag = "?"

    def on_message_received(self, m):
        f = {"tag": self.tag, "id": m.arbitration_id, "data": m.data.hex()}
        # The heartbeat repeats with the wall clock: one of it is the vector.
        if not (frames and frames[-1] == f):
            frames.append(f)


def od():
    d = canopen.ObjectDictionary()
    for index, name, dt, access, value in [
        (0x1000, "device type", canopen.objectdictionary.UNSIGNED32, "ro", 0x00020192),
        (0x6040, "controlword", canopen.objectdictionary.UNSIGNED16, "rw", 0),
        (0x6041, "statusword", canopen.objectdictionary.UNSIGNED16, "ro", 0x0250),
        (0x6060, "modes of operation", canopen.objectdictionary.INTEGER8, "rw", 0),
        (0x6071, "target torque", canopen.objectdictionary.INTEGER16, "rw", 0),
        (0x6076, "motor rated torque", canopen.objectdictionary.UNSIGNED32, "rw", 2390),
        (0x1006, "communication cycle period", canopen.objectdictionary.UNSIGNED32, "rw", 0),
    ]:
        v = canopen.objectdictionary.ODVariable(name, index, 0)
        v.data_type = dt
        v.access_type = access
        v.default = value
        d.add_object(v)
    return d


def main():
    rec = Recorder()
    bus_c = can.interface.Bus(interface="virtual", channel=CHANNEL, receive_own_messages=False)
    tap = can.interface.Bus(interface="virtual", channel=CHANNEL)
    notifier = can.Notifier(tap, [rec])
    server_net = canopen.Network()
    server_net.connect(interface="virtual", channel=CHANNEL)
    local = canopen.LocalNode(5, od())
    server_net.add_node(local)
    client_net = canopen.Network(bus_c)
    client_net.connect_kwargs = {}
    client_net.notifier = can.Notifier(bus_c, client_net.listeners, 1)
    remote = canopen.RemoteNode(5, od())
    client_net.add_node(remote)

    def step(tag, f):
        rec.tag = tag
        f()
        time.sleep(0.05)

    step("sdo upload 0x1000", lambda: remote.sdo.upload(0x1000, 0))
    step("sdo upload 0x6041", lambda: remote.sdo.upload(0x6041, 0))
    step("sdo download 0x6040 = 0x000f (2 bytes)", lambda: remote.sdo.download(0x6040, 0, (0x0F).to_bytes(2, "little")))
    step("sdo download 0x6060 = 10 (1 byte)", lambda: remote.sdo.download(0x6060, 0, bytes([10])))
    step("sdo download 0x6071 = -418 (2 bytes)", lambda: remote.sdo.download(0x6071, 0, (-418).to_bytes(2, "little", signed=True)))
    step("sdo download 0x1006 = 2000 (4 bytes)", lambda: remote.sdo.download(0x1006, 0, (2000).to_bytes(4, "little")))

    def readonly():
        try:
            remote.sdo.download(0x6041, 0, (1).to_bytes(2, "little"))
        except canopen.SdoAbortedError:
            pass

    step("sdo download 0x6041 refused (read only)", readonly)

    def missing():
        try:
            remote.sdo.upload(0x2000, 0)
        except canopen.SdoAbortedError:
            pass

    step("sdo upload 0x2000 refused (no object)", missing)
    for cmd in ["OPERATIONAL", "STOPPED", "PRE-OPERATIONAL", "RESET", "RESET COMMUNICATION"]:
        step("nmt " + cmd + " node 5", lambda c=cmd: setattr(remote.nmt, "state", c))
    step("nmt OPERATIONAL all", lambda: client_net.send_message(0, bytes([1, 0])))
    step("sync", lambda: client_net.sync.transmit())
    step("sync counter 7", lambda: client_net.sync.transmit(7))
    step("emcy 0x4210 register 0x09", lambda: local.emcy.send(0x4210, 0x09, b"\x01\x02\x03\x04\x05"))
    step("emcy reset", lambda: local.emcy.reset())
    rec.tag = "heartbeat"
    local.nmt.state = "OPERATIONAL"
    local.nmt.start_heartbeat(10)
    time.sleep(0.05)
    local.nmt.stop_heartbeat()
    time.sleep(0.02)
    notifier.stop()
    client_net.notifier.stop()
    server_net.disconnect()
    tap.shutdown()
    bus_c.shutdown()
    print(json.dumps({"source": "canopen " + canopen.__version__ + ", python-can " + can.__version__, "frames": frames}, indent=1))


main()
