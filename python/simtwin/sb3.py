"""The batch as a Stable-Baselines3 vector environment (SB3 has its own `VecEnv`, not Gymnasium's).

    from stable_baselines3 import SAC
    from simtwin import VecEnv
    from simtwin.sb3 import SB3VecEnv
    model = SAC("MlpPolicy", SB3VecEnv(VecEnv(16)), learning_starts=1000).learn(20_000)

At a time limit SB3 bootstraps from `infos[i]["terminal_observation"]` (the observation that ended
the episode) when `infos[i]["TimeLimit.truncated"]` is set; both are filled from the batch, with
`infos[i]["episode"]` (return and length, as SB3's Monitor writes it) and `infos[i]["is_success"]`.
"""

import inspect

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv as _SB3VecEnv


class SB3VecEnv(_SB3VecEnv):
    def __init__(self, venv):
        if venv.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError("SB3VecEnv: Stable-Baselines3 expects environments that reset themselves (SAME_STEP)")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions = None
        self._returns = np.zeros(venv.num_envs)
        self._lengths = np.zeros(venv.num_envs, dtype=int)

    def reset(self):
        # `seed(s)` sets one seed per environment (s, s+1, ...), which the batch reads as seed s.
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        options = [o for o in self._options if o]
        obs, _ = self.venv.reset(seed=seeds, options=options[0] if options else None)
        self._reset_seeds()
        self._reset_options()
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
        if dones.any():
            final = info["final_info"]
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = info["final_obs"][i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                infos[i]["episode"] = {"r": float(self._returns[i]), "l": int(self._lengths[i])}
                infos[i]["is_success"] = bool(final["success"][i])
                self._returns[i] = 0.0
                self._lengths[i] = 0
        return obs, reward, dones, infos

    def close(self):
        self.venv.close()

    def _indices(self, indices):
        if indices is None:
            return list(range(self.num_envs))
        return [int(indices)] if isinstance(indices, (int, np.integer)) else [int(i) for i in indices]

    def get_attr(self, attr_name, indices=None):
        # The batch's attributes are the same for every environment in it.
        return [getattr(self.venv, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name, value, indices=None):
        if len(self._indices(indices)) != self.num_envs:
            raise ValueError(f"set_attr({attr_name!r}): the batch's attributes are shared; set them for all environments")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        """Calls `method_name` of the batch. A method that takes `env_idx` (get_state, set_state,
        get_params, set_params) gets `indices` and its dict of rows comes back as one dict per
        environment; any other is called once for the batch, its result given to every index."""
        idx = self._indices(indices)
        method = getattr(self.venv, method_name)
        if "env_idx" in inspect.signature(method).parameters:
            result = method(*method_args, env_idx=idx, **method_kwargs)
            if isinstance(result, dict):
                return [{k: v[i] for k, v in result.items()} for i in range(len(idx))]
            return [result] * len(idx)
        return [method(*method_args, **method_kwargs)] * len(idx)

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._indices(indices))
