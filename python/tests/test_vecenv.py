"""The Python API over the batched engine: Gymnasium's checker, the vector API's contract, the
demonstration as a policy, bad input, and a short Stable-Baselines3 SAC run."""

import os

import numpy as np
import pytest
import gymnasium as gym
from gymnasium.utils.env_checker import check_env

import simtwin
from simtwin import DemoPolicy, Env, VecEnv


def test_gymnasiums_environment_checker_passes():
    # skip_render_check: no render mode yet.
    check_env(Env(seed=3), skip_render_check=True)


def test_the_vector_api_has_batched_spaces_and_arrays():
    env = VecEnv(8, seed=1)
    assert isinstance(env, gym.vector.VectorEnv)
    assert env.single_observation_space.shape == (simtwin.OBS_DIM,)
    assert env.observation_space.shape == (8, simtwin.OBS_DIM)
    assert env.action_space.shape == (8, env.single_action_space.shape[0])
    obs, info = env.reset(seed=5)
    assert obs.shape == (8, simtwin.OBS_DIM) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    obs2, _ = env.reset(seed=5)
    np.testing.assert_array_equal(obs, obs2)
    act = env.action_space.sample()
    o, r, term, trunc, info = env.step(act)
    assert o.shape == obs.shape and r.shape == (8,) and r.dtype == np.float32
    assert term.dtype == bool and trunc.dtype == bool and not term.any() and not trunc.any()
    assert info["opening"].shape == (8,) and info["wrench"].shape == (8, 3)


def test_the_same_seed_gives_the_same_episode_and_another_seed_another():
    def run(seed):
        env = VecEnv(4, seed=seed)
        env.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = []
        for _ in range(20):
            o, r, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            out.append(o)
        return np.stack(out)

    a, b, c = run(11), run(11), run(12)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-4
    # Without a seed a reset starts fresh episodes; the seed brings the first ones back.
    env = VecEnv(4, seed=11)
    first, _ = env.reset()
    again, _ = env.reset()
    assert np.abs(first - again).max() > 1e-6
    back, _ = env.reset(seed=11)
    np.testing.assert_array_equal(first, back)


def test_an_episode_ends_at_the_time_limit_with_its_final_observation():
    env = VecEnv(2, seed=2)
    obs, _ = env.reset()
    first = obs.copy()
    for step in range(env.episode_steps):
        obs, r, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
        if step < env.episode_steps - 1:
            assert not trunc.any()
    assert trunc.all() and not term.any()
    assert info["_final_obs"].all() and info["_final_info"].all()
    final = np.stack(info["final_obs"])
    # The next episode's first observation is returned; the one that ended the episode is apart.
    assert np.abs(final - obs).max() > 1e-3
    assert np.isfinite(info["final_info"]["episode_return"]).all() and info["final_info"]["_episode_return"].all()
    # The next episode starts where episodes start (randomised afresh: near, not equal to, the first).
    assert np.abs(obs - first).max() < 0.5


def test_the_demonstration_opens_drawers_from_python():
    env = VecEnv(4, seed=21)
    env.reset()
    policy = DemoPolicy(env)
    successes = []
    for _ in range(env.episode_steps):
        _, _, _, trunc, info = env.step(policy())
        if trunc.any():
            successes.extend(info["final_info"]["success"][trunc])
    assert len(successes) == 4
    assert sum(successes) >= 3, successes


def test_bad_input_is_named():
    env = VecEnv(3)
    with pytest.raises(ValueError, match=r"actions: shape \[3, 2\], expected \(3, 8\)"):
        env._batch.step(np.zeros((3, 2), np.float32))
    with pytest.raises(ValueError, match="backend"):
        VecEnv(2, backend="tpu")
    with pytest.raises(Exception, match="num_envs = 0"):
        VecEnv(0)
    with pytest.raises(Exception, match="nosuch.toml"):
        VecEnv(2, config="nosuch.toml")
    # NaN actions: the configured rule (an error naming the environment, by default) holds here too.
    bad = np.zeros(env.action_space.shape, np.float32)
    bad[1, 0] = np.nan
    with pytest.raises(Exception, match="(?i)non-finite|nan"):
        env.step(bad)


def test_render_draws_the_batch_into_a_rerun_recording(tmp_path):
    path = tmp_path / "render.rrd"
    if not simtwin.HAS_RERUN:
        # The default extension: the mode is refused with how to build one that draws.
        with pytest.raises(Exception, match="--features rerun"):
            VecEnv(2, render_mode="rerun", rerun_path=path)
        return
    env = VecEnv(2, render_mode="rerun", rerun_path=path, rerun_envs=2, seed=1)
    env.reset(seed=1)
    for _ in range(10):
        env.step(env.demo_actions())
        env.render()
    env.close()
    # Every link of two robots and two cabinets, ten frames: far more than an empty recording's header.
    assert path.stat().st_size > 20_000


def test_the_paper_preset_has_six_actions():
    env = VecEnv(2, preset="paper")
    assert env.single_action_space.shape == (6,)


def test_the_gpu_backend_on_lavapipe_matches_the_cpu_backend():
    try:
        gpu = VecEnv(2, backend="gpu", adapter="software", seed=4)
    except Exception as e:  # no Vulkan driver at all: say so, and fail in CI
        if os.environ.get("CI"):
            raise
        pytest.skip(f"no software Vulkan adapter: {e}")
    cpu = VecEnv(2, backend="cpu", seed=4)
    o_c, _ = cpu.reset()
    o_g, _ = gpu.reset()
    np.testing.assert_allclose(o_c, o_g, atol=2e-3)
    for _ in range(30):
        a = DemoPolicy(cpu)()
        o_c, r_c, *_ = cpu.step(a)
        o_g, r_g, *_ = gpu.step(a)
    np.testing.assert_allclose(o_c, o_g, atol=2e-3)
    np.testing.assert_allclose(r_c, r_g, atol=0.05)


def test_stable_baselines3_sac_trains_on_the_batch():
    sb3 = pytest.importorskip("stable_baselines3") if not os.environ.get("CI") else __import__("stable_baselines3")
    import torch
    from simtwin.sb3 import SB3VecEnv

    torch.manual_seed(0)
    venv = SB3VecEnv(VecEnv(4, seed=7))
    model = sb3.SAC("MlpPolicy", venv, learning_starts=400, batch_size=128, train_freq=1, gradient_steps=1, seed=0, verbose=0)
    before = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(total_timesteps=3000)
    # Every environment finished an episode (500 steps): the transitions, time-limit flags included,
    # are in the buffer, and the actor moved.
    assert model.replay_buffer.size() * venv.num_envs >= 2900
    assert model.num_timesteps >= 3000
    assert len(model.ep_info_buffer) >= 4
    moved = max((a - b).abs().max().item() for a, b in zip(model.actor.parameters(), before))
    assert moved > 1e-4
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (4, venv.action_space.shape[0]) and np.isfinite(action).all()
