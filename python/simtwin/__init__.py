"""SimTwin from Python: the batched Baxter + cabinet task as Gymnasium environments.

- `VecEnv`: Gymnasium's vector-environment API over the whole batch (CPU or GPU engine). By default
  each environment resets on its own when its episode ends, in the same step
  (`AutoresetMode.SAME_STEP`, declared in `metadata`): the observation returned is the next episode's
  first, `info["final_obs"]` and `info["final_info"]` (masked by `info["_final_obs"]` and
  `info["_final_info"]`) hold the observation and info that ended it. With
  `autoreset_mode=AutoresetMode.NEXT_STEP` (what Gymnasium's own wrappers assume) the step that ends
  an episode returns its last observation and the next step returns the next episode's first (its
  action unused, reward 0, no flags); with `AutoresetMode.DISABLED` an ended environment waits for
  `reset(options={"reset_mask": mask})`.
- `Env`: one environment as a `gymnasium.Env` (what Gymnasium's environment checker takes).
- `DemoPolicy`: the scripted demonstration, as a policy over a `VecEnv`.
- `simtwin.sb3.SB3VecEnv`: the same batch for Stable-Baselines3.
- `gym.make("SimTwin/OpenDrawer-v0")` and `gym.make_vec("SimTwin/OpenDrawer-v0", num_envs=1024)`
  build `Env` and `VecEnv` once this package is imported (or with the id `"simtwin:SimTwin/OpenDrawer-v0"`).

Episodes end only at the time limit (`truncated`; `terminated` is always false) or where the solver
failed and the environment was reset (`truncated`, with `final_info["solver_failure"]`).
"""

import json

import numpy as np
import gymnasium as gym
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from ._simtwin import HAS_RERUN, OBS_DIM, PARAM_FIELDS, Batch, config_json

__all__ = [
    "VecEnv",
    "Env",
    "DemoPolicy",
    "StepBuffers",
    "Batch",
    "load_config",
    "OBS_DIM",
    "PARAM_FIELDS",
    "HAS_RERUN",
    "ENV_ID",
]

ENV_ID = "SimTwin/OpenDrawer-v0"

# What every step reports for every environment, and what only the step that ends an episode does.
_STEP_KEYS = ("opening", "abstract_state", "wrench", "estimated_wrench")
_EPISODE_KEYS = ("episode_return", "success", "solver_failure")
_MODES = (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED)


def load_config(path=None):
    """The configuration as a dict: the TOML file `path` (as `simtwin train --config` takes), or the
    embedded default. Change it and pass it as `VecEnv(config=...)`."""
    return json.loads(config_json(None if path is None else str(path)))


def _merged(base, changes, where=""):
    """`base` with the entries of `changes` put in, table by table; a key `base` lacks is an error
    (as in a config file)."""
    out = dict(base)
    for key, value in changes.items():
        name = f"{where}{key}"
        if key not in base:
            raise KeyError(f"config: no entry {name!r} (the entries there: {', '.join(sorted(base))})")
        if isinstance(value, dict) and isinstance(base[key], dict):
            out[key] = _merged(base[key], value, name + ".")
        else:
            out[key] = value
    return out


def _without_none(value):
    # TOML has no null: an absent optional entry is what None means.
    if isinstance(value, dict):
        return {k: _without_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_without_none(v) for v in value]
    return value


def _batch(num_envs, backend, adapter, config, preset, seed, max_episode_steps):
    if isinstance(config, dict) or max_episode_steps is not None:
        cfg = load_config() if config is None else config
        if not isinstance(cfg, dict):
            cfg = load_config(cfg)
        cfg = _merged(load_config(), cfg)
        if max_episode_steps is not None:
            cfg = _merged(cfg, {"task": {"episode_steps": int(max_episode_steps)}})
        text = json.dumps(_without_none(cfg))
        return Batch(num_envs, backend, adapter, None, preset, seed, text)
    return Batch(num_envs, backend, adapter, None if config is None else str(config), preset, seed)


def _spaces(batch):
    obs = spaces.Box(-np.inf, np.inf, shape=(batch.obs_dim,), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(batch.action_dim,), dtype=np.float32)
    return obs, act


def _engine_seed(seed, num_envs):
    """One seed for the engine from `reset(seed=...)`. The engine keys every environment's stream on
    (seed, environment, episode): an int is that seed; a list `[s, s+1, ..., s+n-1]` (how Gymnasium
    spreads an int over sub-environments) is `s`; any other list of ints gives a seed drawn from the
    whole list (the same list, the same episodes); a list of None is no seed."""
    if seed is None or isinstance(seed, (int, np.integer)):
        return None if seed is None else int(seed)
    seeds = list(seed)
    if len(seeds) != num_envs:
        raise ValueError(f"reset: {len(seeds)} seeds for {num_envs} environments")
    if all(s is None for s in seeds):
        return None
    if any(s is None for s in seeds):
        raise ValueError("reset: a list of seeds is all ints or all None (the batch is seeded as one)")
    seeds = [int(s) for s in seeds]
    if seeds == list(range(seeds[0], seeds[0] + num_envs)):
        return seeds[0]
    hi, lo = np.random.SeedSequence(seeds).generate_state(2, np.uint32)
    return (int(hi) << 32) | int(lo)


class StepBuffers:
    """Arrays `VecEnv.step_into` writes each step's results into: `obs`, `final_obs` (`(num_envs,
    obs_dim)` float32), `reward` (float32), `terminated`, `truncated` (bool), and `info`, the per-step
    info arrays (`opening`, `abstract_state`, `wrench`, `estimated_wrench`, `episode_return`,
    `success`, `solver_failure`; the last three meaningful where `truncated`). `torch.from_numpy` of
    any of them is a tensor over the same memory, which every later step updates in place."""

    def __init__(self, env):
        n, d = env.num_envs, env.single_observation_space.shape[0]
        self.obs = np.zeros((n, d), np.float32)
        self.final_obs = np.zeros((n, d), np.float32)
        self.reward = np.zeros(n, np.float32)
        self.terminated = np.zeros(n, bool)
        self.truncated = np.zeros(n, bool)
        self.info = {
            "opening": np.zeros(n, np.float32),
            "abstract_state": np.zeros(n, np.uint8),
            "wrench": np.zeros((n, 3), np.float32),
            "estimated_wrench": np.zeros((n, 3), np.float32),
            "episode_return": np.zeros(n, np.float32),
            "success": np.zeros(n, bool),
            "solver_failure": np.zeros(n, bool),
        }


class VecEnv(gym.vector.VectorEnv):
    """`num_envs` environments of the cabinet task stepped as one batch.

    backend: "cpu", "gpu" or "auto"; adapter: "hardware" or "software" (Mesa's lavapipe, for the GPU
    backend without a GPU); config: a TOML file as `simtwin train --config` takes, or a dict (all of
    `load_config()` or only the entries to change, as `{"task": {"episode_steps": 100}}`); preset:
    "released" (8 joint actions) or "paper" (6); seed: episode randomisation and sensor noise;
    max_episode_steps: the episode's length in steps (else the config's `task.episode_steps`);
    autoreset_mode: `AutoresetMode.SAME_STEP` (default), `NEXT_STEP` or `DISABLED`.
    render_mode "rerun": `render()` draws the first `rerun_envs` environments in 3D (every link with its
    collision shapes, the contacts and their forces, the drawer) into a Rerun recording, the file
    `rerun_path` (`rerun FILE.rrd` opens it) or a running viewer at `rerun_connect`; it needs the
    extension built with the `rerun` feature (README, From Python).
    """

    metadata = {"render_modes": ["rerun"], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs=1024, backend="cpu", adapter="hardware", config=None, preset=None, seed=0,
                 render_mode=None, rerun_path=None, rerun_connect=None, rerun_envs=4,
                 autoreset_mode=AutoresetMode.SAME_STEP, max_episode_steps=None):
        if render_mode not in (None, "rerun"):
            raise ValueError(f"render_mode={render_mode!r}: the modes are None and 'rerun'")
        autoreset_mode = AutoresetMode(autoreset_mode)
        if autoreset_mode not in _MODES:
            raise ValueError(f"autoreset_mode={autoreset_mode}: the modes are SAME_STEP, NEXT_STEP and DISABLED")
        self._batch = _batch(num_envs, backend, adapter, config, preset, seed, max_episode_steps)
        if render_mode == "rerun":
            if rerun_path is None and rerun_connect is None:
                raise ValueError("render_mode='rerun' needs rerun_path (an .rrd file) or rerun_connect (a viewer's URL)")
            self._batch.open_view(None if rerun_path is None else str(rerun_path), rerun_connect, rerun_envs)
        self.metadata = {**type(self).metadata, "autoreset_mode": autoreset_mode}
        self.autoreset_mode = autoreset_mode
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(self._batch)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = render_mode
        self.episode_steps = self._batch.episode_steps
        self.control_dt = self._batch.control_dt
        self.engine = self._batch.engine
        self.dof_names = self._batch.dof_names
        self.body_names = self._batch.body_names
        # NEXT_STEP and DISABLED: environments whose episode ended (the engine has started the next
        # one, and holds its first observation) and the observations the caller was last given.
        self._ended = np.zeros(num_envs, bool)
        self._last_obs = None

    @property
    def batch(self):
        if self._batch is None:
            raise RuntimeError("the environment is closed")
        return self._batch

    @property
    def config(self):
        """The configuration the batch was built from, as a dict (`VecEnv(config=env.config)` builds
        the same batch)."""
        return json.loads(self.batch.config_json)

    def reset(self, *, seed=None, options=None):
        """A seed (an int, or a list, see `_engine_seed`) rebuilds the batch on it and starts at
        episode 0; without one, every environment starts its next episode. Options:
        `{"reset_mask": bool array (num_envs,)}` (Gymnasium) or `{"env_idx": indices}` (as ManiSkill
        and Isaac Lab name it) reset those environments only, the others going on where they are."""
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        idx = options.pop("env_idx", None)
        if options:
            raise ValueError(f"reset: unknown options {sorted(options)} (the options: reset_mask, env_idx)")
        if mask is not None and idx is not None:
            raise ValueError("reset: give reset_mask or env_idx, not both")
        if idx is not None:
            mask = np.zeros(self.num_envs, bool)
            mask[np.asarray(idx, dtype=np.int64)] = True
        if mask is not None:
            mask = np.asarray(mask)
            if mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
                raise ValueError(f"reset: reset_mask must be a bool array of shape ({self.num_envs},), "
                                 f"got {mask.dtype} {mask.shape}")
            if seed is not None:
                raise ValueError("reset: the batch is seeded as one; seed a full reset, not a masked one")
            return self._reset_masked(mask), {}
        engine_seed = _engine_seed(seed, self.num_envs)
        if engine_seed is not None:
            self.action_space.seed(engine_seed)
            obs = self.batch.reset(engine_seed)
        elif self._ended.any():
            # The ended environments already started their next episode.
            obs = self._reset_masked(np.ones(self.num_envs, bool))
        else:
            obs = self.batch.reset(None)
        self._ended[:] = False
        self._last_obs = obs.copy() if self.autoreset_mode != AutoresetMode.SAME_STEP else None
        return obs, {}

    def _reset_masked(self, mask):
        go = np.flatnonzero(mask & ~self._ended)
        now = self.batch.reset_some(go.tolist()) if len(go) else self.batch.obs
        if self.autoreset_mode != AutoresetMode.SAME_STEP and self._last_obs is not None:
            obs = self._last_obs.copy()
            obs[mask] = now[mask]
            self._last_obs = obs.copy()
        else:
            obs = now
        self._ended[mask] = False
        return obs

    def _check_actions(self, actions):
        if self.autoreset_mode == AutoresetMode.DISABLED and self._ended.any():
            raise RuntimeError(f"step: environments {np.flatnonzero(self._ended).tolist()} ended their episode; "
                               "reset them first (autoreset_mode DISABLED: reset(options={'reset_mask': mask}))")
        return np.ascontiguousarray(actions, dtype=np.float32).reshape(self.num_envs, -1)

    def step(self, actions):
        obs, reward, done, final_obs, info = self.batch.step(self._check_actions(actions))
        terminated = np.zeros(self.num_envs, dtype=bool)
        again = self._restart_ended()
        if again is not None:
            obs = self.batch.obs
            reward[again] = 0.0
            done[again] = False
        return self._finish(obs, done, final_obs, info, reward, terminated, again)

    def _restart_ended(self):
        """NEXT_STEP: the environments whose episode ended at the last step start the next one now.
        The engine started it then and has just stepped it with an action that, in this mode, is not
        used: it starts over (the same episode, its draws keyed on the episode's index), so the
        caller sees the episode's first observation and the engine's return counts from there."""
        if self.autoreset_mode != AutoresetMode.NEXT_STEP or not self._ended.any():
            return None
        again = self._ended.copy()
        self.batch.reset_some(np.flatnonzero(again).tolist(), again=True)
        self._ended[:] = False
        return again

    def _finish(self, obs, done, final_obs, info, reward, terminated, again=None):
        # Gymnasium's convention for per-environment info: a `_key` mask beside each key, set where
        # that environment has the entry this step.
        n = self.num_envs
        out = {}
        if self.autoreset_mode != AutoresetMode.SAME_STEP:
            # No reset in this step from the caller's view: its observation is the one that ended it.
            obs = np.where(done[:, None], final_obs, obs)
            # A NEXT_STEP reset step has no info of its own (what the engine measured belongs to the
            # step it took over).
            stepped = np.ones(n, bool) if again is None else ~again
            for key in _STEP_KEYS:
                out[key], out["_" + key] = info[key], stepped
            if done.any():
                for key in _EPISODE_KEYS:
                    out[key], out["_" + key] = info[key], done
            self._ended |= done
            self._last_obs = obs.copy()
            return obs, reward, terminated, done, out
        # SAME_STEP: where an episode ended, the step's info belongs to `final_info` and the
        # observation returned is the next episode's first.
        running = ~done
        for key in _STEP_KEYS:
            out[key], out["_" + key] = info[key], running
        if done.any():
            final = {}
            for key in _STEP_KEYS + _EPISODE_KEYS:
                final[key], final["_" + key] = info[key], done
            out["final_info"], out["_final_info"] = final, done
            final_objs = np.full(n, None, dtype=object)
            for i in np.flatnonzero(done):
                final_objs[i] = final_obs[i]
            out["final_obs"], out["_final_obs"] = final_objs, done
        return obs, reward, terminated, done, out

    def step_into(self, actions, out):
        """One step into `out` (a `StepBuffers`): the observations, rewards, flags and info arrays
        are written in place, with the interpreter's lock released while the engine steps. Where an
        episode ended, `out.obs` holds the next episode's first observation and `out.final_obs` the
        one that ended it (SAME_STEP), or `out.obs` the one that ended it (NEXT_STEP, DISABLED; a
        NEXT_STEP reset step writes the next episode's first observation, reward 0, no flags)."""
        self.batch.step_into(self._check_actions(actions), out.obs, out.reward, out.truncated, out.final_obs,
                             out.info)
        out.terminated[:] = False
        again = self._restart_ended()
        if again is not None:
            out.obs[again] = self.batch.obs[again]
            out.reward[again] = 0.0
            out.truncated[again] = False
        if self.autoreset_mode != AutoresetMode.SAME_STEP:
            done = out.truncated
            out.obs[done] = out.final_obs[done]
            self._ended |= done
            self._last_obs = out.obs.copy()
        return out

    def make_buffers(self):
        """A `StepBuffers` for this batch."""
        return StepBuffers(self)

    def get_state(self, env_idx=None):
        """The environments' present (CPU engine) as a dict of arrays, a row per environment (all, or
        those of `env_idx`): the solver's state, the physical parameters, the task's bookkeeping and
        the observation. `set_state` puts it back."""
        state = self.batch.get_state()
        if env_idx is None:
            return state
        rows = np.asarray(env_idx, dtype=np.int64)
        return {k: v[rows] for k, v in state.items()}

    def set_state(self, state, env_idx=None):
        """Puts environments back where `get_state` found them: row `i` of `state` goes to
        environment `env_idx[i]` (all environments, in order, without `env_idx`). Returns every
        environment's observation. The environments then step exactly as they did from there."""
        rows = np.arange(self.num_envs) if env_idx is None else np.asarray(env_idx, dtype=np.int64).reshape(-1)
        fixed = {
            "physics": np.ascontiguousarray(state["physics"], np.float32),
            "params": np.ascontiguousarray(state["params"], np.float32),
            "targets": np.ascontiguousarray(state["targets"], np.float32),
            "handle_start": np.ascontiguousarray(state["handle_start"], np.float32),
            "episode": np.ascontiguousarray(state["episode"], np.uint32),
            "step": np.ascontiguousarray(state["step"], np.uint32),
            "episode_return": np.ascontiguousarray(state["episode_return"], np.float32),
            "gripped": np.ascontiguousarray(state["gripped"], bool),
        }
        obs = self.batch.set_state(rows.tolist(), fixed)
        self._ended[rows] = False
        if self._last_obs is not None:
            self._last_obs[rows] = obs[rows]
        return obs

    def get_params(self, env_idx=None):
        """The physical parameters each environment steps with now, by name (`PARAM_FIELDS`):
        arrays `(num_envs, k)`, their columns the DOFs (`dof_names`: kp, kd, damping, friction,
        q_offset) or bodies (`body_names`: mass_scale, inertia_scale) where `k` is their count, and
        `(num_envs,)` for one number. The randomisation table draws friction, damping, the inertias,
        the drawer's mass, the cabinet's place and the contact friction anew each episode."""
        params = {k: (v[:, 0] if v.shape[1] == 1 else v) for k, v in self.batch.get_params().items()}
        if env_idx is None:
            return params
        rows = np.asarray(env_idx, dtype=np.int64)
        return {k: v[rows] for k, v in params.items()}

    def set_params(self, params, env_idx=None):
        """Sets the named parameters (any subset of `get_params`'s) of the environments `env_idx`
        (all without), row `i` for environment `env_idx[i]`; a scalar or one row is used for all of
        them. They hold until each environment's episode ends; the next one draws its own."""
        rows = np.arange(self.num_envs) if env_idx is None else np.asarray(env_idx, dtype=np.int64).reshape(-1)
        widths = dict(PARAM_FIELDS)
        fixed = {}
        for name, value in params.items():
            if name not in widths:
                raise KeyError(f"set_params: no parameter {name!r} (the parameters: {', '.join(widths)})")
            k = widths[name]
            v = np.asarray(value, dtype=np.float32)
            v = v.reshape(-1, 1) if k == 1 else (v.reshape(1, k) if v.ndim == 1 else v)
            v = np.ascontiguousarray(np.broadcast_to(v, (len(rows), k)))
            fixed[name] = v
        self.batch.set_params(rows.tolist(), fixed)

    @property
    def episode(self):
        """Each environment's episode number (the engine's; 0 is the first after a seed)."""
        return self.batch.episode

    def render(self):
        """Draws the batch as it is now into the Rerun view (render_mode "rerun"), as its next frame."""
        if self.render_mode == "rerun":
            self.batch.render()

    def demo_actions(self):
        """The scripted demonstration's actions for every environment now, `(num_envs, action_dim)`."""
        return self.batch.demo_actions()

    def bench_rust(self, steps, seed=0):
        """Env-steps/s of the same batch stepped with random actions in a Rust loop (no Python)."""
        return self.batch.bench_rust(steps, seed)

    def close_extras(self, **kwargs):
        # Dropping the batch drops the engine (its threads' work, a GPU's buffers) and the 3D view.
        self._batch = None


class DemoPolicy:
    """The scripted demonstration as a policy over a `VecEnv` or an `Env`: `policy(obs)` gives the
    action of every environment (the demonstration reads the simulator's state, not `obs`)."""

    def __init__(self, env):
        self._env = env.unwrapped if isinstance(env, gym.Env) else env

    def __call__(self, obs=None):
        return self._env.demo_actions()


class Env(gym.Env):
    """One environment of the cabinet task (a batch of one that resets when told to)."""

    metadata = {"render_modes": ["rerun"]}

    def __init__(self, backend="cpu", adapter="hardware", config=None, preset=None, seed=0,
                 render_mode=None, rerun_path=None, rerun_connect=None, max_episode_steps=None):
        self._vec = VecEnv(1, backend, adapter, config, preset, seed, render_mode, rerun_path, rerun_connect, 1,
                           autoreset_mode=AutoresetMode.DISABLED, max_episode_steps=max_episode_steps)
        self.observation_space = self._vec.single_observation_space
        self.action_space = self._vec.single_action_space
        self.render_mode = render_mode

    @property
    def vec(self):
        """The batch of one underneath (for `get_state`, `set_params`, ...)."""
        return self._vec

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self.action_space.seed(seed)
        if options:
            raise ValueError(f"reset: unknown options {sorted(options)} (a single environment takes none)")
        obs, info = self._vec.reset(seed=seed)
        return obs[0], info

    def demo_actions(self):
        return self._vec.demo_actions()[0]

    def render(self):
        self._vec.render()

    def step(self, action):
        obs, reward, terminated, truncated, info = self._vec.step(np.asarray(action, dtype=np.float32)[None, :])
        one = {k: v[0] for k, v in info.items() if not k.startswith("_") and info["_" + k][0]}
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), one

    def close(self):
        self._vec.close()
        super().close()


gym.register(id=ENV_ID, entry_point="simtwin:Env", vector_entry_point="simtwin:VecEnv")
