"""SimTwin from Python: the batched Baxter + cabinet task as Gymnasium environments.

- `VecEnv`: Gymnasium's vector-environment API over the whole batch (CPU or GPU engine). Each
  environment resets on its own when its episode ends, in the same step (Gymnasium's "same-step"
  autoreset): the observation returned is the next episode's first, and `info["final_obs"]` holds the
  one that ended it where `info["_final_obs"]` is set.
- `Env`: one environment as a `gymnasium.Env` (what Gymnasium's environment checker takes).
- `DemoPolicy`: the scripted demonstration, as a policy over a `VecEnv`.
- `simtwin.sb3.SB3VecEnv`: the same batch for Stable-Baselines3.

Episodes end only at the time limit (`truncated`; `terminated` is always false) or where the solver
failed and the environment was reset (`truncated`, with `info["solver_failure"]`).
"""

import numpy as np
import gymnasium as gym
from gymnasium import spaces
from gymnasium.vector.utils import batch_space

from ._simtwin import HAS_RERUN, OBS_DIM, Batch

__all__ = ["VecEnv", "Env", "DemoPolicy", "Batch", "OBS_DIM", "HAS_RERUN"]

try:  # Gymnasium 1.1 and later name the autoreset mode; 1.0 knows only its default (next step).
    from gymnasium.vector import AutoresetMode

    _SAME_STEP = {"autoreset_mode": AutoresetMode.SAME_STEP}
except ImportError:
    _SAME_STEP = {}


# Info entries that only environments whose episode ended this step carry.
_EPISODE_KEYS = ("episode_return", "success", "solver_failure")


def _spaces(batch):
    obs = spaces.Box(-np.inf, np.inf, shape=(batch.obs_dim,), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(batch.action_dim,), dtype=np.float32)
    return obs, act


class VecEnv(gym.vector.VectorEnv):
    """`num_envs` environments of the cabinet task stepped as one batch.

    backend: "cpu", "gpu" or "auto"; adapter: "hardware" or "software" (Mesa's lavapipe, for the GPU
    backend without a GPU); config: a TOML file as `simtwin train --config` takes; preset: "released"
    (8 joint actions) or "paper" (6); seed: episode randomisation and sensor noise.
    render_mode "rerun": `render()` draws the first `rerun_envs` environments in 3D (every link with its
    collision shapes, the contacts and their forces, the drawer) into a Rerun recording, the file
    `rerun_path` (`rerun FILE.rrd` opens it) or a running viewer at `rerun_connect`; it needs the
    extension built with the `rerun` feature (README, From Python).
    """

    metadata = {"render_modes": ["rerun"], **_SAME_STEP}

    def __init__(self, num_envs=1024, backend="cpu", adapter="hardware", config=None, preset=None, seed=0,
                 render_mode=None, rerun_path=None, rerun_connect=None, rerun_envs=4):
        if render_mode not in (None, "rerun"):
            raise ValueError(f"render_mode={render_mode!r}: the modes are None and 'rerun'")
        self._batch = Batch(num_envs, backend, adapter, None if config is None else str(config), preset, seed)
        if render_mode == "rerun":
            if rerun_path is None and rerun_connect is None:
                raise ValueError("render_mode='rerun' needs rerun_path (an .rrd file) or rerun_connect (a viewer's URL)")
            self._batch.open_view(None if rerun_path is None else str(rerun_path), rerun_connect, rerun_envs)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(self._batch)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = render_mode
        self.episode_steps = self._batch.episode_steps
        self.control_dt = self._batch.control_dt
        self.engine = self._batch.engine

    def reset(self, *, seed=None, options=None):
        """A seed rebuilds the batch on it and starts at episode 0 (an int; one seed for the whole
        batch, as the engine derives each environment's stream from it); without one, every
        environment starts its next episode."""
        if isinstance(seed, (list, tuple)):
            seed = seed[0]
        if seed is not None:
            self.action_space.seed(seed)
        obs = self._batch.reset(None if seed is None else int(seed))
        return obs, {}

    def step(self, actions):
        actions = np.ascontiguousarray(actions, dtype=np.float32).reshape(self.num_envs, -1)
        obs, reward, done, final_obs, info = self._batch.step(actions)
        terminated = np.zeros(self.num_envs, dtype=bool)
        # Gymnasium's convention for per-environment info: a `_key` mask beside each key that only
        # some environments have this step.
        for key in _EPISODE_KEYS:
            info["_" + key] = done
        info["_final_obs"] = done
        # Gymnasium's object array of final observations: filled only where an episode ended.
        info["final_obs"] = np.empty(self.num_envs, dtype=object)
        for i in np.flatnonzero(done):
            info["final_obs"][i] = final_obs[i]
        info["final_obs_array"] = final_obs
        return obs, reward, terminated, done, info

    def render(self):
        """Draws the batch as it is now into the Rerun view (render_mode "rerun"), as its next frame."""
        if self.render_mode == "rerun":
            self._batch.render()

    def demo_actions(self):
        """The scripted demonstration's actions for every environment now, `(num_envs, action_dim)`."""
        return self._batch.demo_actions()

    def bench_rust(self, steps, seed=0):
        """Env-steps/s of the same batch stepped with random actions in a Rust loop (no Python)."""
        return self._batch.bench_rust(steps, seed)

    def close_extras(self, **kwargs):
        self._batch = None


class DemoPolicy:
    """The scripted demonstration as a policy over a `VecEnv` or an `Env`: `policy(obs)` gives the
    action of every environment (the demonstration reads the simulator's state, not `obs`)."""

    def __init__(self, env):
        self._env = env.unwrapped if isinstance(env, gym.Env) else env

    def __call__(self, obs=None):
        return self._env.demo_actions()


class Env(gym.Env):
    """One environment of the cabinet task (a batch of one)."""

    metadata = {"render_modes": ["rerun"]}

    def __init__(self, backend="cpu", adapter="hardware", config=None, preset=None, seed=0,
                 render_mode=None, rerun_path=None, rerun_connect=None):
        self._vec = VecEnv(1, backend, adapter, config, preset, seed, render_mode, rerun_path, rerun_connect, 1)
        self.observation_space = self._vec.single_observation_space
        self.action_space = self._vec.single_action_space
        self.render_mode = render_mode
        self._reset_obs = None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self.action_space.seed(seed)
        if seed is None and self._reset_obs is not None:
            # The batch already started the next episode when the last one ended.
            obs, self._reset_obs = self._reset_obs, None
            return obs, {}
        obs, info = self._vec.reset(seed=seed)
        self._reset_obs = None
        return obs[0], info

    def demo_actions(self):
        return self._vec.demo_actions()[0]

    def render(self):
        self._vec.render()

    def step(self, action):
        obs, reward, terminated, truncated, info = self._vec.step(np.asarray(action, dtype=np.float32)[None, :])
        one = {
            k: v[0]
            for k, v in info.items()
            if not k.startswith("_") and k not in ("final_obs", "final_obs_array") and (truncated[0] or k not in _EPISODE_KEYS)
        }
        if truncated[0]:
            self._reset_obs = obs[0]
            obs = info["final_obs_array"]
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), one
