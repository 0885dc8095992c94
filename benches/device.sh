#!/usr/bin/env bash
# The device check: everything a GPU should be measured on, in one run of at most five minutes on one
# GPU (the build before it not counted): physics alone from 1,024 to 65,536 environments (the CPU engine
# beside it at 1,024 and 4,096), the device-resident training loop at 4,096 environments, the learner's
# updates per second on the GPU at batch 256 and 4,096, and the GPU's parity with the CPU reference.
# Writes OUT/device.json and OUT/device.png (`simtwin bench --all`).
#
#   benches/device.sh [OUT]            a hardware GPU
#   benches/device.sh --small [OUT]    small sizes on the software adapter (lavapipe), as CI runs it
set -euo pipefail
cd "$(dirname "$0")/.."

small=()
adapter=hardware
if [[ "${1:-}" == "--small" ]]; then
    small=(--small)
    adapter=software
    shift
fi
out="${1:-runs/device-$(date +%s)}"

# The learner on the simulator's GPU needs the gpu-learner feature; without it the loop would run
# host-mediated with the CPU learner and the check would not measure what it names.
cargo build --release --features gpu-learner
timeout 330 target/release/simtwin bench --all "${small[@]}" --adapter "$adapter" --out "$out"
