"""Gymnasium 1.2's contract for the batch: autoreset modes, final observations and infos with their
masks, seeds, masked resets, Gymnasium's vector wrappers over 1,024 environments, registration,
state save and restore, per-environment parameters, the config as a dict, stepping into caller
arrays, and close()."""

import os
import threading
import time

import numpy as np
import pytest
import gymnasium as gym
from gymnasium.vector import AutoresetMode
from gymnasium.utils.env_checker import check_env

import simtwin
from simtwin import Env, VecEnv

GYM_1_2 = tuple(int(x) for x in gym.__version__.split(".")[:2]) == (1, 2)


def short(steps):
    return {"task": {"episode_steps": steps}}


def random_actions(env, seed):
    rng = np.random.default_rng(seed)
    return lambda: rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)


def test_the_autoreset_mode_is_declared():
    assert VecEnv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    for mode in (AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED):
        assert VecEnv(2, autoreset_mode=mode).metadata["autoreset_mode"] is mode
    with pytest.raises(ValueError):
        VecEnv(2, autoreset_mode="every_other_step")


def test_same_step_autoreset_reports_final_obs_and_final_info_with_masks():
    env = VecEnv(3, config=short(4), seed=1)
    obs, _ = env.reset(seed=1)
    act = random_actions(env, 0)
    for step in range(3):
        obs, r, term, trunc, info = env.step(act())
        assert "final_obs" not in info and "final_info" not in info
        assert info["_opening"].all() and info["opening"].shape == (3,)
    obs, r, term, trunc, info = env.step(act())
    assert trunc.all() and not term.any()
    assert info["_final_obs"].all() and info["_final_info"].all()
    assert info["final_obs"].dtype == object and info["final_obs"][0].shape == (simtwin.OBS_DIM,)
    final = info["final_info"]
    for key in ("opening", "abstract_state", "wrench", "estimated_wrench", "episode_return", "success", "solver_failure"):
        assert final["_" + key].all(), key
    # The step's own entries moved to final_info: where every episode ended, none stay at the top.
    assert not info["_opening"].any()
    # The observation returned is the next episode's first: the episode counter moved on.
    assert (env.episode == 1).all()
    assert np.abs(np.stack(info["final_obs"]) - obs).max() > 1e-4


def _first_episode_beside_same_step(mode):
    """A batch in `mode` and a self-resetting one, the same actions through the first episode (4
    steps): the ending step's observation is the one that ended the episode, and its info carries
    the episode's end. Returns both batches, the action stream and the ending step of each."""
    same = VecEnv(3, config=short(4), seed=2)
    env = VecEnv(3, config=short(4), seed=2, autoreset_mode=mode)
    same.reset(seed=2)
    env.reset(seed=2)
    act = random_actions(env, 1)
    for _ in range(4):
        a = act()
        o_s, r_s, _, t_s, info_s = same.step(a)
        o, r, _, t, info = env.step(a)
    assert t.all() and "final_obs" not in info
    np.testing.assert_array_equal(o, np.stack(info_s["final_obs"]))
    np.testing.assert_array_equal(r, r_s)
    np.testing.assert_array_equal(info["episode_return"], info_s["final_info"]["episode_return"])
    assert info["_episode_return"].all()
    return same, env, act, o_s, o


def test_disabled_autoreset_waits_for_a_masked_reset():
    same, env, act, o_s, o = _first_episode_beside_same_step(AutoresetMode.DISABLED)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(act())
    mask = np.array([True, False, True])
    o2, _ = env.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(o2[mask], o_s[mask])
    np.testing.assert_array_equal(o2[1], o[1])
    with pytest.raises(RuntimeError, match=r"\[1\]"):
        env.step(act())
    o3, _ = env.reset(options={"reset_mask": ~mask})
    np.testing.assert_array_equal(o3, o_s)
    # Reset as told, the batch steps on as the self-resetting one does.
    a = act()
    np.testing.assert_array_equal(env.step(a)[0], same.step(a)[0])


def test_next_step_autoreset_returns_the_last_observation_then_the_next_episodes_first():
    same, env, act, o_s, _ = _first_episode_beside_same_step(AutoresetMode.NEXT_STEP)
    # The reset step: its action is not used, the observation is the next episode's first (the one
    # the self-resetting batch returned), reward 0, no flags, no step info.
    o2, r2, term2, t2, info2 = env.step(np.full(env.action_space.shape, 1.0, np.float32))
    np.testing.assert_array_equal(o2, o_s)
    assert (r2 == 0).all() and not term2.any() and not t2.any()
    assert not info2["_opening"].any() and "episode_return" not in info2
    # From there it steps as the self-resetting batch did from that observation, to the episode's end.
    for k in range(4):
        a = act()
        o_s, r_s, _, t_s, info_s = same.step(a)
        o, r, _, t, info = env.step(a)
        np.testing.assert_allclose(r, r_s, rtol=1e-6, atol=1e-6)
        if k < 3:
            np.testing.assert_array_equal(o, o_s)
    assert t.all() and t_s.all()
    np.testing.assert_allclose(info["episode_return"], info_s["final_info"]["episode_return"], rtol=1e-6)
    # step_into does the same.
    buf = env.make_buffers()
    env.step_into(act(), buf)
    np.testing.assert_array_equal(buf.obs, o_s)
    assert (buf.reward == 0).all() and not buf.truncated.any()


def test_a_masked_reset_starts_the_next_episode_of_those_environments_only():
    a, b, c = (VecEnv(4, seed=3) for _ in range(3))
    for env in (a, b, c):
        env.reset(seed=3)
    act = random_actions(a, 2)
    for _ in range(10):
        x = act()
        for env in (a, b, c):
            env.step(x)
    mask = np.array([False, True, False, True])
    o_a, _ = a.reset(options={"reset_mask": mask})
    o_c, _ = c.reset(options={"env_idx": [1, 3]})
    o_b, _ = b.reset()  # every environment's next episode
    np.testing.assert_array_equal(o_a[mask], o_b[mask])
    np.testing.assert_array_equal(o_a, o_c)
    np.testing.assert_array_equal(a.episode, [0, 1, 0, 1])
    x = act()
    s_a, s_b = a.step(x)[0], b.step(x)[0]
    np.testing.assert_array_equal(s_a[mask], s_b[mask])
    assert np.abs(s_a[~mask] - s_b[~mask]).max() > 1e-4
    with pytest.raises(ValueError, match="reset_mask"):
        a.reset(options={"reset_mask": np.array([1, 0, 1, 0])})
    with pytest.raises(ValueError, match="unknown options"):
        a.reset(options={"nosuch": 1})


def test_seeds_from_a_list():
    env = VecEnv(4)
    by_int, _ = env.reset(seed=9)
    by_list, _ = env.reset(seed=[9, 10, 11, 12])  # Gymnasium's spreading of one int
    np.testing.assert_array_equal(by_int, by_list)
    l1, _ = env.reset(seed=[5, 1, 7, 3])
    l2, _ = env.reset(seed=[5, 1, 7, 3])
    l3, _ = env.reset(seed=[5, 1, 7, 4])
    np.testing.assert_array_equal(l1, l2)
    assert np.abs(l1 - l3).max() > 1e-6
    none, _ = env.reset(seed=[None] * 4)
    assert np.abs(none - l3).max() > 1e-6  # the next episode, not a reseed
    with pytest.raises(ValueError, match="3 seeds for 4"):
        env.reset(seed=[1, 2, 3])


def _episodes_by_hand(env, steps, act):
    """Runs `steps` steps, returning the engine's episode rows (env, return) as they end."""
    rows = []
    for _ in range(steps):
        _, _, _, trunc, info = env.step(act())
        if trunc.any():
            rows += [(i, float(info["final_info"]["episode_return"][i])) for i in np.flatnonzero(trunc)]
    return rows


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED])
def test_record_episode_statistics_over_1024_environments_matches_the_engine(mode):
    n, steps = 1024, 12
    env = gym.wrappers.vector.RecordEpisodeStatistics(VecEnv(n, config=short(steps), seed=4, autoreset_mode=mode))
    env.reset(seed=4)
    act = random_actions(env, 3)
    first_reward = None
    episodes = []  # (episode index, RecordEpisodeStatistics' returns, the engine's returns, first rewards)
    rewards_since_end = np.zeros(n)
    # NEXT_STEP spends one step on each reset.
    for t in range(2 * steps + (mode == AutoresetMode.NEXT_STEP)):
        obs, r, term, trunc, info = env.step(act())
        if t % steps == 0:
            first_reward = r.astype(np.float64)
        if trunc.any():
            assert trunc.all()  # every environment starts together and runs the same length
            engine = info["final_info"]["episode_return"] if mode == AutoresetMode.SAME_STEP else info["episode_return"]
            episodes.append((info["episode"]["r"].copy(), engine.astype(np.float64), first_reward, info["episode"]["l"].copy()))
            if mode == AutoresetMode.DISABLED:
                env.reset(options={"reset_mask": trunc})
    assert len(episodes) == 2
    (r0, e0, _, l0), (r1, e1, f1, l1) = episodes
    # The first episode: the wrapper's returns are the engine's, for every environment.
    np.testing.assert_allclose(r0, e0, rtol=1e-5, atol=1e-4)
    assert (l0 == steps).all()
    if mode != AutoresetMode.SAME_STEP or not GYM_1_2:
        np.testing.assert_allclose(r1, e1, rtol=1e-5, atol=1e-4)
        assert (l1 == steps).all()
    else:
        # Gymnasium 1.2's wrapper counts a same-step autoreset as if the next step were a reset
        # step: from the second episode on it leaves out each episode's first reward and step (fixed
        # in Gymnasium's later releases). The engine's returns are whole; the gap is that reward.
        np.testing.assert_allclose(r1, e1 - f1, rtol=1e-5, atol=1e-4)
        assert (l1 == steps - 1).all()
    assert np.abs(e0 - e1).max() > 1e-3  # two different episodes, not one counted twice


def test_normalize_observation_over_next_step_autoreset():
    # Gymnasium 1.2's NormalizeObservation asks for next-step autoreset: over it, the running
    # statistics are those of every observation the caller was given, reset steps included.
    make = lambda: VecEnv(8, config=short(5), seed=5, autoreset_mode=AutoresetMode.NEXT_STEP)
    env, bare = gym.wrappers.vector.NormalizeObservation(make()), make()
    env.reset(seed=5)
    raw = [bare.reset(seed=5)[0]]
    act = random_actions(env, 2)
    for _ in range(13):  # two episodes and their reset steps
        a = act()
        obs, _, _, _, _ = env.step(a)
        raw.append(bare.step(a)[0])
        assert obs.shape == (8, simtwin.OBS_DIM) and np.isfinite(obs).all()
    raw = np.concatenate(raw).astype(np.float64)
    np.testing.assert_allclose(env.obs_rms.mean, raw.mean(0), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(env.obs_rms.var, raw.var(0), rtol=1e-3, atol=1e-5)


def test_normalize_reward_and_clip_action_wrap_the_batch():
    # NormalizeObservation asserts next-step autoreset in Gymnasium 1.2 (above); the other wrappers
    # must run over the default, same-step batch.
    env = gym.wrappers.vector.ClipAction(gym.wrappers.vector.NormalizeReward(VecEnv(8, config=short(5), seed=5)))
    env.reset(seed=5)
    for _ in range(6):
        obs, r, _, trunc, info = env.step(np.full(env.action_space.shape, 3.0, np.float32))
        assert obs.shape == (8, simtwin.OBS_DIM) and np.isfinite(r).all()
    if GYM_1_2:
        with pytest.raises(AssertionError):
            gym.wrappers.vector.NormalizeObservation(VecEnv(2))


def test_the_vector_contract():
    # Gymnasium 1.2 ships no checker for vector environments; these are the checks its own
    # environment checker makes, over the batch.
    env = VecEnv(5, config=short(3), seed=6)
    o1, info = env.reset(seed=6)
    assert isinstance(info, dict) and env.observation_space.contains(o1)
    o2, _ = env.reset(seed=6)
    np.testing.assert_array_equal(o1, o2)
    env.action_space.seed(0)
    for _ in range(4):
        out = env.step(env.action_space.sample())
        obs, r, term, trunc, info = out
        assert env.observation_space.contains(obs)
        assert r.shape == (5,) and r.dtype == np.float32 and term.dtype == np.bool_ and trunc.dtype == np.bool_
        for key, value in info.items():
            if isinstance(value, np.ndarray) and not key.startswith("_"):
                assert info["_" + key].shape == (5,) and len(value) == 5, key
    env.close()
    assert env.closed


def test_gym_make_and_make_vec_build_the_registered_environment():
    env = gym.make(simtwin.ENV_ID, seed=7, max_episode_steps=20)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=7)
    assert obs.shape == (simtwin.OBS_DIM,)
    env.close()
    venv = gym.make_vec(simtwin.ENV_ID, num_envs=1024)
    assert isinstance(venv, VecEnv) and venv.num_envs == 1024
    assert venv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    obs, _ = venv.reset(seed=0)
    obs, *_ = venv.step(venv.action_space.sample())
    assert obs.shape == (1024, simtwin.OBS_DIM)
    venv.close()
    # The module prefix imports the package itself.
    assert gym.make_vec("simtwin:" + simtwin.ENV_ID, num_envs=2, config=short(5)).episode_steps == 5


def test_stable_baselines3_environment_checker_passes():
    sb3 = pytest.importorskip("stable_baselines3") if not os.environ.get("CI") else __import__("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    sb3_check_env(Env(seed=8), warn=True)


def test_state_saved_and_restored_replays_the_same_steps():
    env = VecEnv(4, config=short(30), seed=10)
    env.reset(seed=10)
    act = random_actions(env, 4)
    for _ in range(12):
        env.step(act())
    saved = env.get_state()
    actions = [act() for _ in range(25)]  # crosses the episode's end at step 30
    first = [env.step(a) for a in actions]
    env.set_state(saved)
    second = [env.step(a) for a in actions]
    for (o1, r1, _, t1, _), (o2, r2, _, t2, _) in zip(first, second):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(t1, t2)
    # One environment alone: environment 2 goes back 5 steps and repeats them, the others go on.
    env.set_state(saved)
    for a in actions[:5]:
        env.step(a)
    env.set_state({k: v[[2]] for k, v in saved.items()}, env_idx=[2])
    for j in range(5):
        x = actions[5 + j].copy()
        x[2] = actions[j][2]
        o = env.step(x)[0]
        np.testing.assert_array_equal(o[2], first[j][0][2])
        np.testing.assert_array_equal(o[[0, 1, 3]], first[5 + j][0][[0, 1, 3]])
    gpu = _software_gpu(2)
    if gpu is not None:
        with pytest.raises(Exception, match="CPU engine"):
            gpu.get_state()


def _software_gpu(n):
    try:
        return VecEnv(n, backend="gpu", adapter="software", seed=4)
    except Exception:
        if os.environ.get("CI"):
            raise
        return None


def test_per_environment_parameters_are_read_and_set_between_steps():
    a, b = VecEnv(3, seed=11), VecEnv(3, seed=11)
    a.reset(seed=11)
    b.reset(seed=11)
    p = a.get_params()
    assert set(p) == {name for name, _ in simtwin.PARAM_FIELDS}
    widths = dict(simtwin.PARAM_FIELDS)
    assert p["kp"].shape == (3, widths["kp"]) and widths["kp"] >= len(a.dof_names)
    assert p["contact_friction"].shape == (3,)
    # The randomisation table draws each environment's own friction and masses.
    assert np.unique(p["contact_friction"]).size == 3
    act = random_actions(a, 5)
    for _ in range(5):
        x = act()
        a.step(x)
        b.step(x)
    # Environment 1 loses its drives: it sags, the others do not notice.
    a.set_params({"kp": np.zeros_like(p["kp"][1])}, env_idx=[1])
    assert (a.get_params()["kp"][1] == 0).all() and (a.get_params()["kp"][0] == p["kp"][0]).all()
    for _ in range(10):
        x = act()
        o_a, *_ = a.step(x)
        o_b, *_ = b.step(x)
    np.testing.assert_array_equal(o_a[[0, 2]], o_b[[0, 2]])
    assert np.abs(o_a[1] - o_b[1]).max() > 1e-3
    with pytest.raises(KeyError, match="nosuch"):
        a.set_params({"nosuch": 1.0})
    with pytest.raises(ValueError, match="finite"):
        a.set_params({"payload_mass": np.nan})


def test_the_config_as_a_dict():
    cfg = simtwin.load_config()
    assert cfg["task"]["episode_steps"] > 0 and "physics" in cfg
    env = VecEnv(2, config={"task": {"episode_steps": 7}}, seed=12)
    assert env.episode_steps == 7 and env.config["task"]["episode_steps"] == 7
    again = VecEnv(2, config=env.config, seed=12)
    np.testing.assert_array_equal(env.reset(seed=12)[0], again.reset(seed=12)[0])
    with pytest.raises(KeyError, match="task.nosuch"):
        VecEnv(2, config={"task": {"nosuch": 1}})
    with pytest.raises(Exception, match="config dict"):
        VecEnv(2, config={"physics": {"substeps": 0}})


def test_step_into_fills_the_callers_arrays_and_torch_sees_them_without_a_copy():
    a, b = VecEnv(6, config=short(4), seed=13), VecEnv(6, config=short(4), seed=13)
    a.reset(seed=13)
    b.reset(seed=13)
    out = a.make_buffers()
    act = random_actions(a, 6)
    try:
        import torch
    except ImportError:
        if os.environ.get("CI"):
            raise
        torch = None
    view = torch.from_numpy(out.obs) if torch is not None else None
    for _ in range(4):
        x = act()
        a.step_into(x, out)
        o, r, term, trunc, info = b.step(x)
        np.testing.assert_array_equal(out.obs, o)
        np.testing.assert_array_equal(out.reward, r)
        np.testing.assert_array_equal(out.truncated, trunc)
        np.testing.assert_array_equal(out.info["opening"], info["opening"])
        if view is not None:
            np.testing.assert_array_equal(view.numpy(), o)
            assert view.data_ptr() == out.obs.ctypes.data
    assert trunc.all()
    np.testing.assert_array_equal(out.final_obs, np.stack(info["final_obs"]))
    np.testing.assert_array_equal(out.info["episode_return"], info["final_info"]["episode_return"])
    with pytest.raises(ValueError, match="obs"):
        a.batch.step_into(x, np.zeros((5, simtwin.OBS_DIM), np.float32), out.reward, out.truncated, out.final_obs)


def test_the_engine_steps_with_the_interpreter_released():
    env = VecEnv(256, seed=14)
    env.reset(seed=14)
    x = np.zeros(env.action_space.shape, np.float32)
    count, stop = [0], [False]

    def spin():
        while not stop[0]:
            count[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        during = []
        for _ in range(5):
            c0 = count[0]
            env.batch.step(x)  # the extension alone: no Python runs in this thread meanwhile
            during.append(count[0] - c0)
    finally:
        stop[0] = True
        t.join()
    # Holding the lock through a step (tens of milliseconds) would leave the other thread a few
    # switches at most; released, it counts on throughout.
    assert max(during) > 1000, during


def test_close_reaches_the_engine():
    env = VecEnv(2)
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(np.zeros(env.action_space.shape, np.float32))
    one = Env()
    one.close()
    assert one.vec.closed
    with pytest.raises(RuntimeError, match="closed"):
        one.reset()
