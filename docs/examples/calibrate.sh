#!/usr/bin/env bash
# A complete calibration of every sensor of one emulated Shimmer through the JSON-RPC API,
# with curl and jq: the six faces of each accelerometer, the gyroscope's rest and three
# turns, the magnetometer's rotation; each solved with the best method, then written to the
# device. The emulator's control channel (docs/emulator.md) moves the device where a person
# or a lab robot would.
#
#   ./scripts/demo &                     # or: shimmercald --simulate N --simulate-control-port P
#   docs/examples/calibrate.sh [DEVICE]  # DEVICE: sim-1 (the default), sim-2, ...
#
# Environment: SHIMMERCAL_URL (default http://127.0.0.1:8750), SHIMMERCAL_CONTROL (the
# emulator control channel, default 127.0.0.1:8751), SHIMMERCAL_TOKEN (when the daemon has
# a token).
set -euo pipefail

url="${SHIMMERCAL_URL:-http://127.0.0.1:8750}"
control="${SHIMMERCAL_CONTROL:-127.0.0.1:8751}"
device="${1:-sim-1}"
# The daemon names its emulated devices sim-1, sim-2, ...; the control channel numbers the
# same devices from 0.
index=$(( ${device#sim-} - 1 ))

auth=()
[ -n "${SHIMMERCAL_TOKEN:-}" ] && auth=(-H "Authorization: Bearer $SHIMMERCAL_TOKEN")

# rpc METHOD PARAMS_JSON: prints the result; an error goes to stderr and ends the script.
# curl --retry waits as long as Retry-After says when the daemon answers 429 (rateLimited) or
# 503 (draining); every other error is a JSON-RPC error with data.code and a hint.
rpc() {
  local request reply
  request=$(jq -nc --arg m "$1" --argjson p "$2" '{jsonrpc: "2.0", id: 1, method: $m, params: $p}')
  reply=$(curl -sS --retry 5 "${auth[@]}" -H 'Content-Type: application/json' -d "$request" "$url/rpc")
  if jq -e 'has("error")' <<<"$reply" >/dev/null; then
    jq -r --arg m "$1" '"\($m) failed: \(.error.data.code): \(.error.message)" +
                        (if .error.data.hint then " (\(.error.data.hint))" else "" end)' <<<"$reply" >&2
    exit 1
  fi
  jq -c '.result' <<<"$reply"
}

# The emulator's control channel: one line per command, one JSON reply line each.
exec 3<>"/dev/tcp/${control%:*}/${control##*:}"
ctl() {
  local reply
  printf '%s\n' "$1" >&3
  IFS= read -r reply <&3
  if ! jq -e '.ok' <<<"$reply" >/dev/null; then
    echo "emulator: $1 -> $reply" >&2
    exit 1
  fi
}

# Waits (at most $2 s) until the run of sensor $1 has no step in progress; prints its status.
settle() {
  local status deadline=$((SECONDS + $2))
  while :; do
    status=$(rpc calibration.status "{\"device\": \"$device\", \"sensor\": \"$1\"}")
    if ! jq -e 'has("active_step")' <<<"$status" >/dev/null; then
      echo "$status"
      return
    fi
    if [ "$SECONDS" -ge "$deadline" ]; then
      echo "$1: $(jq -r '.active_step | "\(.step): \(.message)"' <<<"$status") after $2 s" >&2
      exit 1
    fi
    sleep 0.2
  done
}

# A rotation that ends by itself: begin it, make the motion, wait for the run.
rotation() {  # SENSOR STEP MOTION BOUND_S
  rpc calibration.beginStep "{\"device\": \"$device\", \"sensor\": \"$1\", \"step\": \"$2\"}" >/dev/null
  ctl "$3"
  local last
  last=$(settle "$1" "$4" | jq -c '.completed_steps[-1] // {}')
  if [ "$(jq -r '.step // ""' <<<"$last")" != "$2" ]; then
    echo "$1 $2 did not complete (see calibration.status and the daemon's log)" >&2
    exit 1
  fi
  echo "$1 $2: $(jq -r '.message' <<<"$last")"
}

solve() {  # SENSOR
  local r
  r=$(rpc calibration.solve "{\"device\": \"$device\", \"sensor\": \"$1\", \"method\": \"best\"}")
  jq -r --arg s "$1" '"\($s) solved (\(.method)): " +
      ([.solution.quality[:2][] | "\(.name) \(.value * 10000 | round / 10000) \(.unit)"] | join(", "))' <<<"$r"
}

connected=$(rpc device.connect "{\"device\": \"$device\"}")
echo "$device: $(jq -r '"\(.hardware), \(.firmware)"' <<<"$connected")"
has() { jq -e --arg s "$1" '.chips | has($s)' <<<"$connected" >/dev/null; }

for sensor in lnAccel wrAccel; do
  has "$sensor" || continue
  rpc calibration.start "{\"device\": \"$device\", \"sensor\": \"$sensor\"}" >/dev/null
  # Ends on z+: the gyroscope's steps begin lying flat.
  for face in x+ x- y+ y- z- z+; do
    ctl "face $index $face"
    # Step "face" with faces [$face] captures $face once the device lies still on it, however
    # far the stream lags behind the command; the named step would refuse the face still up.
    r=$(rpc calibration.beginStep \
          "{\"device\": \"$device\", \"sensor\": \"$sensor\", \"step\": \"face\", \"faces\": [\"$face\"]}")
    echo "$sensor $(jq -r '.summary.message' <<<"$r")"
  done
  solve "$sensor"
done

if has gyro; then
  rpc calibration.start "{\"device\": \"$device\", \"sensor\": \"gyro\"}" >/dev/null
  # The device lies still on z+: the rest, then one clockwise turn about each axis, each
  # ending by itself once the device is still again.
  r=$(rpc calibration.beginStep "{\"device\": \"$device\", \"sensor\": \"gyro\", \"step\": \"stationary\"}")
  echo "gyro $(jq -r '.summary.message' <<<"$r")"
  for axis in x y z; do
    rotation gyro "rotate-$axis" "turn $index $axis 360 4" 60
    ctl "wait-idle $index"
  done
  solve gyro
fi

if has mag; then
  rpc calibration.start "{\"device\": \"$device\", \"sensor\": \"mag\"}" >/dev/null
  # Turned through every orientation; the step ends by itself at its coverage target.
  rotation mag rotate-xyz "tumble $index 240" 300
  solve mag
fi

written=$(rpc params.writeToDevice "{\"device\": \"$device\"}")
echo "written to $device: $(jq -r '[.written[] | .sensor] | join(", ")' <<<"$written")"
