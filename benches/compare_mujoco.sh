#!/usr/bin/env bash
# Per-core comparison of SimTwin's CPU solver with MuJoCo on the same Baxter + cabinet scene, same
# physics step (1/600 s), same control rate (60 Hz), same action scheme (random joint-velocity targets,
# gripper closed on the handle, reset to the grasp every 100 control steps). Both run on one thread,
# one after the other, in this one command; the ratio is of their medians.
#
#   python3 -m venv venv && venv/bin/pip install mujoco numpy
#   PYTHON=venv/bin/python benches/compare_mujoco.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
STEPS=${STEPS:-2000}
REPEATS=${REPEATS:-5}
cargo build --release -q
ours=$(taskset -c 0 ./target/release/simtwin bench --backend cpu --envs 1 --threads 1 --steps "$STEPS" --repeats "$REPEATS" --episode-steps 100 --json)
theirs=$(taskset -c 0 "$PYTHON" benches/mujoco/baxter_cabinet.py --json --steps "$STEPS" --repeats "$REPEATS" --episode-steps 100 --grasp-depth 0.02 --grasp-y 0.0 2>/dev/null)
echo "simtwin: $ours"
echo "mujoco:  $theirs"
"$PYTHON" - "$ours" "$theirs" <<'PY'
import json, sys
a, b = json.loads(sys.argv[1]), json.loads(sys.argv[2])
print(f"env-steps/s per core: simtwin {a['env_steps_per_s']:.0f}, mujoco {b['env_steps_per_s']:.0f} "
      f"(mujoco.rollout {b.get('rollout_env_steps_per_s', float('nan')):.0f}); "
      f"ratio simtwin/mujoco = {a['env_steps_per_s'] / b['env_steps_per_s']:.2f}; "
      f"mean contacts simtwin {a['mean_active_contacts']:.2f}, mujoco {b['mean_ncon']:.2f}")
PY
