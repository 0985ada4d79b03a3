#!/usr/bin/env bash
# The tracking study of docs/tracking.md: scenarios/panda6_circle.toml at 0.25, 0.5 and 1 Hz
# and scenarios/paper_sinusoid.toml at 0.125, 0.25 and 0.5 Hz (duration: the one-period
# fade-in and three periods), for the reference, proposed and ideal controllers, without
# feed-forward, with the velocity and with the acceleration feed-forward; then the table of
# tools/tracking/table.py over the last two periods of each run.
#
#   cargo build --release -p flexbase-cli
#   tools/tracking/study.sh [OUT]        # OUT default /tmp/flexbase-tracking
#
# Every run is bounded (4–32 s simulated, at most a few seconds of wall time each); 54 runs.
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
out="${1:-/tmp/flexbase-tracking}"
bin="${FLEXBASE_CLI:-$repo/target/release/flexbase}"
mkdir -p "$out"
# run SCENARIO PREFIX HZ: the scenario at HZ for the three controllers and three feed-forwards.
run() {
    local scenario="$1" prefix="$2" hz="$3"
    local period duration from
    period=$(python3 -c "print(1/$hz)")
    duration=$(python3 -c "print(4/$hz)")
    from=$(python3 -c "print(2/$hz)")
    for variant in reference proposed ideal; do
        for ff in none velocity acceleration; do
            name="${prefix}_${hz}Hz_${variant}_${ff}"
            sed -e "s#\"\.\./models/#\"$repo/models/#" \
                -e "s/^name = .*/name = \"$name\"/" \
                -e "s/^variant = .*/variant = \"$variant\"/" \
                -e "s/^feedforward = .*/feedforward = \"$ff\"/" \
                -e "s/^period = .*/period = $period/" \
                -e "s/^ramp = .*/ramp = $period/" \
                -e "s/^duration = .*/duration = $duration/" \
                "$repo/scenarios/$scenario" > "$out/$name.toml"
            timeout 300 "$bin" simulate "$out/$name.toml" --out "$out/$name" > /dev/null
        done
    done
    python3 "$repo/tools/tracking/table.py" --from "$from" "$out"/${prefix}_${hz}Hz_*/
}
for hz in 0.25 0.5 1; do
    run panda6_circle.toml circle "$hz"
done
for hz in 0.125 0.25 0.5; do
    run paper_sinusoid.toml sine "$hz"
done
