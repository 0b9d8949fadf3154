#!/bin/sh
# The comparison of docs/cueing.md on the simulator backend: the brake,
# slalom and lap as `telemetry fake` sends them (Forza packets at 60/s on
# 127.0.0.1), recorded by `telemetry record`, each cued by a two-line
# script with the "car" preset, classical and optimal, each knowing the
# drive ahead (a recorded drive's default) and as live (`preview: false`,
# ALGO-live), run on the simulator (`run --fast`: the virtual clock) and
# reported (`report`: its cueing section, the pose estimated from the log).
#
#   sh cueing/examples/sim_compare.sh [DIR]     (default DIR: cue-sim)
#
# Writes DIR/MANEUVER.csv (the recorded drive), DIR/MANEUVER-ALGO.rhai,
# its log DIR/MANEUVER-ALGO-log.csv and report DIR/MANEUVER-ALGO.txt.
# PORT (default 5399) is the UDP port the fake sends to.
set -eu
out=${1:-cue-sim}
port=${PORT:-5399}
mkdir -p "$out"
cargo build --release --locked -q
mp() { cargo run --release --locked -q -- "$@"; }
for m in brake:10 slalom:20 lap:40; do
    name=${m%%:*}
    seconds=${m##*:}
    # The recorder listens first; the fake sends one maneuver's length.
    mp telemetry record forza --port "$port" --bind 127.0.0.1 \
        --seconds $((seconds + 3)) "$out/$name.csv" &
    recorder=$!
    sleep 1
    mp telemetry fake forza --maneuver "$name" --to "127.0.0.1:$port" \
        --seconds "$seconds"
    wait "$recorder"
    for algo in classical classical-live optimal optimal-live; do
        script="$out/$name-$algo.rhai"
        preview=true
        [ "${algo%-live}" = "$algo" ] || preview=false
        printf 'let car = vehicle("%s.csv");\nplay(cue(car, #{ preset: "car", algorithm: "%s", preview: %s }));\n' \
            "$name" "${algo%-live}" "$preview" >"$script"
        mp run "$script" --fast --log "$out/$name-$algo-log.csv"
        mp report "$out/$name-$algo-log.csv" --out "$out/$name-$algo-report" \
            >"$out/$name-$algo.txt"
    done
done
