"""`python -m simtwin.demo [NUM_ENVS] [BACKEND]`: one episode of the scripted demonstration in every
environment of a batch, from Python; prints the share of drawers opened and the steps per second."""

import sys
import time

import numpy as np

from simtwin import DemoPolicy, VecEnv


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 64
    backend = sys.argv[2] if len(sys.argv) > 2 else "cpu"
    env = VecEnv(n, backend=backend, seed=1)
    env.reset()
    policy = DemoPolicy(env)
    opened = np.zeros(n, dtype=bool)
    t = time.perf_counter()
    for _ in range(env.episode_steps):
        _, _, _, truncated, info = env.step(policy())
        if truncated.any():
            opened |= truncated & info["final_info"]["success"]
    seconds = time.perf_counter() - t
    print(f"{env.engine}: {n} environments, {opened.sum()} of {n} drawers opened by the demonstration "
          f"({n * env.episode_steps / seconds:,.0f} env-steps/s)")


if __name__ == "__main__":
    main()
