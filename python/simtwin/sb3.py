"""The batch as a Stable-Baselines3 vector environment (SB3 has its own `VecEnv`, not Gymnasium's).

    from stable_baselines3 import SAC
    from simtwin import VecEnv
    from simtwin.sb3 import SB3VecEnv
    model = SAC("MlpPolicy", SB3VecEnv(VecEnv(16)), learning_starts=1000).learn(20_000)

At a time limit SB3 bootstraps from `infos[i]["terminal_observation"]` (the observation that ended
the episode) when `infos[i]["TimeLimit.truncated"]` is set; both are filled from the batch.
"""

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv as _SB3VecEnv


class SB3VecEnv(_SB3VecEnv):
    def __init__(self, venv):
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions = None
        self._returns = np.zeros(venv.num_envs)
        self._lengths = np.zeros(venv.num_envs, dtype=int)

    def reset(self):
        # `seed(s)` sets one seed per environment (s, s+1, ...); the batch takes the first for all.
        seeds = getattr(self, "_seeds", None) or [None]
        obs, _ = self.venv.reset(seed=seeds[0])
        if hasattr(self, "_reset_seeds"):
            self._reset_seeds()
        self._returns[:] = 0.0
        self._lengths[:] = 0
        return obs

    def step_async(self, actions):
        self._actions = np.asarray(actions, dtype=np.float32)

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        self._returns += reward
        self._lengths += 1
        infos = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = info["final_obs_array"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            infos[i]["episode"] = {"r": float(self._returns[i]), "l": int(self._lengths[i])}
            infos[i]["is_success"] = bool(info["success"][i])
            self._returns[i] = 0.0
            self._lengths[i] = 0
        return obs, reward, dones, infos

    def close(self):
        self.venv.close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.venv, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        result = getattr(self.venv, method_name)(*args, **kwargs)
        return [result] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._indices(indices))

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else list(indices)
