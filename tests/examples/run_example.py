#!/usr/bin/env python3
"""Runs one of docs/examples against the real shimmercald: starts the daemon with one
emulated device (--simulate 1, fast pacing, the emulator control channel on a free port)
in a temporary state directory, waits for /healthz, runs the example with SHIMMERCAL_URL
and SHIMMERCAL_CONTROL pointing at it, stops the daemon and exits with the example's
status (77, CTest's skip, when a tool the example needs is missing).

    run_example.py --daemon build/daemon/shimmercald [--profile P] [--needs TOOL]... -- COMMAND...
"""
import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--daemon", required=True)
    parser.add_argument("--profile", default="shimmer3-ls016")
    parser.add_argument("--needs", action="append", default=[])
    parser.add_argument("--timeout", type=float, default=600)
    parser.add_argument("command", nargs=argparse.REMAINDER)
    args = parser.parse_args()
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    missing = [tool for tool in args.needs if shutil.which(tool) is None]
    if missing:
        print(f"skipped: {', '.join(missing)} not installed", file=sys.stderr)
        return 77

    with tempfile.TemporaryDirectory(prefix="shimmercal-example-") as state:
        port, control = free_port(), free_port()
        log = open(os.path.join(state, "daemon.log"), "w+")
        daemon = subprocess.Popen(
            [args.daemon, "--listen", f"127.0.0.1:{port}", "--state-dir", state, "--simulate", "1",
             "--simulate-profiles", args.profile, "--simulate-fast", "--simulate-control-port", str(control)],
            stdout=log, stderr=subprocess.STDOUT)
        try:
            url = f"http://127.0.0.1:{port}"
            deadline = time.monotonic() + 30
            while True:
                try:
                    with urllib.request.urlopen(f"{url}/healthz", timeout=1):
                        break
                except OSError:
                    if daemon.poll() is not None or time.monotonic() > deadline:
                        log.seek(0)
                        print(f"shimmercald did not start:\n{log.read()}", file=sys.stderr)
                        return 1
                    time.sleep(0.1)
            env = dict(os.environ, SHIMMERCAL_URL=url, SHIMMERCAL_CONTROL=f"127.0.0.1:{control}")
            try:
                status = subprocess.run(command, env=env, timeout=args.timeout).returncode
            except subprocess.TimeoutExpired:
                print(f"{' '.join(command)} did not finish within {args.timeout:.0f} s", file=sys.stderr)
                status = 1
        finally:
            daemon.send_signal(signal.SIGTERM)
            try:
                daemon.wait(timeout=15)
            except subprocess.TimeoutExpired:
                daemon.kill()
                daemon.wait()
        if status != 0:
            log.seek(0)
            print("---- shimmercald's log (last 60 lines)", file=sys.stderr)
            print("".join(log.readlines()[-60:]), file=sys.stderr)
        return status


if __name__ == "__main__":
    sys.exit(main())
