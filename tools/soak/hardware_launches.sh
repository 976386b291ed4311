#!/usr/bin/env bash
# N launches in a row of the hardware scene against one emulated drive set (release build),
# as a controls engineer would repeat a test on the robot: exit codes, watchdog trips, and the
# `new` controller's settling times per launch. Usage: tools/soak/hardware_launches.sh [N] [OUT]
set -u
n=${1:-20}
out=${2:-out/hardware_launches}
cd "$(dirname "$0")/../.."
cargo build -q --release -p ferroclimb-cli || exit 1
bin=./target/release/ferroclimb
rm -rf "$out"; mkdir -p "$out"
$bin emulate drives scenes/paper_platform_hw.ron > "$out/emulator.log" 2>&1 &
emulator=$!
trap 'kill $emulator 2>/dev/null' EXIT
sleep 2
for i in $(seq 1 "$n"); do
    $bin launch scenes/paper_platform_hw.ron --out "$out/$i" > "$out/$i.out" 2> "$out/$i.err"
    echo "launch $i exit $?" | tee -a "$out/exits.txt"
done
echo "exit 0: $(grep -c 'exit 0$' "$out/exits.txt") of $n"
echo "watchdog trips: $(cat "$out"/*.err | grep -c 'watchdog: no fresh')"
echo "settling of \`new\` (x_e, y_e, θ_e to 0.01), count:"
grep -h "^  new " "$out"/*.out | sed -E 's/.*x_e ([^,]*), y_e ([^,]*), θ_e ([^;]*);.*/  \1 \2 \3/' | sort | uniq -c
