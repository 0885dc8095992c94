"""Env-steps per second of `simtwin.VecEnv` from Python against the same batch stepped in Rust.

    python python/bench_vecenv.py --envs 1024 --backend cpu
    python python/bench_vecenv.py --envs 1024 --backend gpu --adapter software

The loops step the same batch with uniform random actions in [-1, 1]; the Python ones make them with
NumPy and call `VecEnv.step` (actions in, new arrays of observations, rewards, flags and the info out,
with Gymnasium's masks) or `VecEnv.step_into` (the same written into arrays made once), the Rust one
(`VecEnv.bench_rust`) loops `CabinetEnv::step` with no interpreter. Repeats alternate between the
three, and the medians and their ratios to Rust are printed as JSON (and written to --out if given).
"""

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np

# Python puts this script's folder first on the path, and there `simtwin/` is the package's source
# without its compiled extension: import the installed package instead.
_here = os.path.dirname(os.path.abspath(__file__))
sys.path = [p for p in sys.path if os.path.abspath(p or os.curdir) != _here]

from simtwin import VecEnv  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", type=int, default=1024)
    ap.add_argument("--backend", default="cpu")
    ap.add_argument("--adapter", default="hardware")
    ap.add_argument("--steps", type=int, default=50, help="control steps per timed repeat")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", help="a JSON file for the result")
    a = ap.parse_args()

    env = VecEnv(a.envs, backend=a.backend, adapter=a.adapter, seed=0)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    shape = env.action_space.shape

    def python_loop():
        t = time.perf_counter()
        for _ in range(a.steps):
            env.step(rng.uniform(-1.0, 1.0, shape).astype(np.float32))
        return a.steps * a.envs / (time.perf_counter() - t)

    out = env.make_buffers()

    def into_loop():
        t = time.perf_counter()
        for _ in range(a.steps):
            env.step_into(rng.uniform(-1.0, 1.0, shape).astype(np.float32), out)
        return a.steps * a.envs / (time.perf_counter() - t)

    python_loop()  # warm-up: first contacts, pipeline caches
    into_loop()
    env.bench_rust(max(1, a.steps // 5))
    py, into, rust = [], [], []
    for r in range(a.repeats):
        py.append(python_loop())
        into.append(into_loop())
        rust.append(env.bench_rust(a.steps, r))
    result = {
        "backend": a.backend,
        "adapter": a.adapter,
        "engine": env.engine,
        "envs": a.envs,
        "steps_per_repeat": a.steps,
        "python_env_steps_per_s": statistics.median(py),
        "python_step_into_env_steps_per_s": statistics.median(into),
        "rust_env_steps_per_s": statistics.median(rust),
        "python_all": py,
        "python_step_into_all": into,
        "rust_all": rust,
    }
    result["ratio"] = result["python_env_steps_per_s"] / result["rust_env_steps_per_s"]
    result["ratio_step_into"] = result["python_step_into_env_steps_per_s"] / result["rust_env_steps_per_s"]
    text = json.dumps(result, indent=2)
    print(text)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
