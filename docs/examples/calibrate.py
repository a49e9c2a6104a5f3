#!/usr/bin/env python3
"""A complete calibration of every sensor of one emulated Shimmer through the JSON-RPC API,
with the Python standard library only: the six faces of each accelerometer, the gyroscope's
rest and three turns, the magnetometer's rotation; each solved with the best method, then
written to the device. The emulator's control channel (docs/emulator.md) moves the device
where a person or a lab robot would.

    ./scripts/demo &                     # or: shimmercald --simulate N --simulate-control-port P
    docs/examples/calibrate.py [DEVICE]  # DEVICE: sim-1 (the default), sim-2, ...

Environment: SHIMMERCAL_URL (default http://127.0.0.1:8750), SHIMMERCAL_CONTROL (the
emulator control channel, default 127.0.0.1:8751), SHIMMERCAL_TOKEN (when the daemon has a
token).
"""
import itertools
import json
import os
import socket
import sys
import time
import urllib.error
import urllib.request

URL = os.environ.get("SHIMMERCAL_URL", "http://127.0.0.1:8750")
CONTROL = os.environ.get("SHIMMERCAL_CONTROL", "127.0.0.1:8751")
TOKEN = os.environ.get("SHIMMERCAL_TOKEN")
_ids = itertools.count(1)


class RpcError(Exception):
    def __init__(self, method, error):
        data = error.get("data", {})
        self.code = data.get("code")
        hint = f" ({data['hint']})" if data.get("hint") else ""
        super().__init__(f"{method} failed: {self.code}: {error.get('message')}{hint}")


def rpc(method, /, **params):
    """One JSON-RPC call over POST /rpc; the result, or RpcError. 429 (rateLimited) and 503
    (draining) are retried after the Retry-After the daemon sends."""
    body = json.dumps({"jsonrpc": "2.0", "id": next(_ids), "method": method, "params": params}).encode()
    headers = {"Content-Type": "application/json"}
    if TOKEN:
        headers["Authorization"] = f"Bearer {TOKEN}"
    for attempt in range(5):
        request = urllib.request.Request(f"{URL}/rpc", data=body, headers=headers)
        try:
            with urllib.request.urlopen(request, timeout=600) as response:
                reply = json.load(response)
            break
        except urllib.error.HTTPError as e:
            if e.code not in (429, 503) or attempt == 4:
                reply = json.load(e)  # the body is a JSON-RPC error too
                break
            time.sleep(float(e.headers.get("Retry-After", "1")))
    if "error" in reply:
        raise RpcError(method, reply["error"])
    return reply["result"]


class Emulator:
    """The emulator's control channel: one command line, one JSON reply line."""

    def __init__(self, address):
        host, port = address.rsplit(":", 1)
        self.sock = socket.create_connection((host, int(port)))
        self.lines = self.sock.makefile("r", encoding="utf-8")

    def __call__(self, command):
        self.sock.sendall((command + "\n").encode())
        reply = json.loads(self.lines.readline())
        if not reply.get("ok"):
            raise RuntimeError(f"emulator: {command} -> {reply}")
        return reply


def settle(device, sensor, bound_s):
    """Waits until the run has no step in progress; its status."""
    deadline = time.monotonic() + bound_s
    while True:
        status = rpc("calibration.status", device=device, sensor=sensor)
        if "active_step" not in status:
            return status
        if time.monotonic() > deadline:
            step = status["active_step"]
            raise RuntimeError(f"{sensor}: {step['step']} still in progress after {bound_s} s: {step.get('message')}")
        time.sleep(0.2)


def rotation(device, sensor, step, motion, emulator, bound_s):
    """A rotation that ends by itself: begin it, make the motion, wait for the run."""
    rpc("calibration.beginStep", device=device, sensor=sensor, step=step)
    emulator(motion)
    done = settle(device, sensor, bound_s)["completed_steps"]
    if not done or done[-1]["step"] != step:
        raise RuntimeError(f"{sensor} {step} did not complete (see calibration.status and the daemon's log)")
    print(f"{sensor} {step}: {done[-1]['message']}")


def solve(device, sensor):
    r = rpc("calibration.solve", device=device, sensor=sensor, method="best")
    figures = ", ".join(f"{q['name']} {q['value']:.4g} {q['unit']}" for q in r["solution"]["quality"][:2])
    print(f"{sensor} solved ({r['method']}): {figures}")


def main():
    device = sys.argv[1] if len(sys.argv) > 1 else "sim-1"
    # The daemon names its emulated devices sim-1, sim-2, ...; the control channel numbers
    # the same devices from 0.
    index = int(device.removeprefix("sim-")) - 1
    emulator = Emulator(CONTROL)

    connected = rpc("device.connect", device=device)
    print(f"{device}: {connected['hardware']}, {connected['firmware']}")
    sensors = connected["chips"]

    for sensor in ("lnAccel", "wrAccel"):
        if sensor not in sensors:
            continue
        rpc("calibration.start", device=device, sensor=sensor)
        for face in ("x+", "x-", "y+", "y-", "z-", "z+"):  # ends on z+: the gyroscope begins lying flat
            emulator(f"face {index} {face}")
            # Step "face" with faces [face] captures that face once the device lies still on
            # it, however far the stream lags behind the command; the named step would refuse
            # the face still up.
            r = rpc("calibration.beginStep", device=device, sensor=sensor, step="face", faces=[face])
            print(f"{sensor} {r['summary']['message']}")
        solve(device, sensor)

    if "gyro" in sensors:
        rpc("calibration.start", device=device, sensor="gyro")
        r = rpc("calibration.beginStep", device=device, sensor="gyro", step="stationary")
        print(f"gyro {r['summary']['message']}")
        for axis in "xyz":
            rotation(device, "gyro", f"rotate-{axis}", f"turn {index} {axis} 360 4", emulator, 60)
            emulator(f"wait-idle {index}")
        solve(device, "gyro")

    if "mag" in sensors:
        rpc("calibration.start", device=device, sensor="mag")
        # Turned through every orientation; the step ends by itself at its coverage target.
        rotation(device, "mag", "rotate-xyz", f"tumble {index} 240", emulator, 300)
        solve(device, "mag")

    written = rpc("params.writeToDevice", device=device)
    print(f"written to {device}: {', '.join(w['sensor'] for w in written['written'])}")


if __name__ == "__main__":
    try:
        main()
    except (RpcError, RuntimeError, OSError) as e:
        print(e, file=sys.stderr)
        sys.exit(1)
