"""SAC from Python on the drawer task: a single-file learner in torch over `simtwin.VecEnv`, after the
Rust trainer's recipe (`simtwin train`): a permanent replay part of scripted demonstrations, a
Q-filtered behaviour-cloning term on them, automatic entropy tuning, twin critics, n-step returns,
bootstrapping at the time limit from `info["final_obs"]`.

    python python/train_sac.py --env-steps 48000 --eval-episodes 256 --out sac.json

Prints (and writes to --out) a JSON summary: the held-out success rate and mean return of the final
deterministic policy, the same for the untrained policy and the scripted demonstration on the same
episodes, and the wall time. `--check-margin M` exits non-zero unless the trained policy's mean
return beats the untrained one's by at least M (the CI's short run).
"""

import argparse
import json
import os
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

# Python puts this script's folder first on the path, and there `simtwin/` is the package's source
# without its compiled extension: import the installed package instead.
_here = os.path.dirname(os.path.abspath(__file__))
sys.path = [p for p in sys.path if os.path.abspath(p or os.curdir) != _here]

from simtwin import DemoPolicy, VecEnv  # noqa: E402

LOG_STD = (-5.0, 2.0)


def mlp(i, o, hidden):
    layers, d = [], i
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    return nn.Sequential(*layers, nn.Linear(d, o))


class Actor(nn.Module):
    def __init__(self, obs_dim, act_dim, hidden):
        super().__init__()
        self.net = mlp(obs_dim, 2 * act_dim, hidden)

    def forward(self, obs):
        mean, log_std = self.net(obs).chunk(2, dim=-1)
        return mean, log_std.clamp(*LOG_STD)

    def sample(self, obs):
        mean, log_std = self(obs)
        std = log_std.exp()
        u = mean + std * torch.randn_like(mean)
        a = torch.tanh(u)
        logp = (-0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * np.log(2 * np.pi)).sum(-1)
        logp = logp - (2 * (np.log(2) - u - F.softplus(-2 * u))).sum(-1)
        return a, logp, torch.tanh(mean)


class Critic(nn.Module):
    def __init__(self, obs_dim, act_dim, hidden):
        super().__init__()
        self.q1, self.q2 = mlp(obs_dim + act_dim, 1, hidden), mlp(obs_dim + act_dim, 1, hidden)

    def forward(self, obs, act):
        x = torch.cat([obs, act], -1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)


class Replay:
    """Transitions with their n-step return already summed (`ret`, `discount` to the bootstrap)."""

    def __init__(self, capacity, obs_dim, act_dim):
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.act = np.zeros((capacity, act_dim), np.float32)
        self.ret = np.zeros(capacity, np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.discount = np.zeros(capacity, np.float32)
        self.size, self.head, self.capacity = 0, 0, capacity

    def add(self, obs, act, ret, next_obs, discount):
        for i in range(len(obs)):
            j = self.head
            self.obs[j], self.act[j], self.ret[j], self.next_obs[j], self.discount[j] = (
                obs[i], act[i], ret[i], next_obs[i], discount[i])
            self.head = (j + 1) % self.capacity
            self.size = min(self.size + 1, self.capacity)

    def sample(self, rng, n):
        i = rng.integers(0, self.size, n)
        return self.obs[i], self.act[i], self.ret[i], self.next_obs[i], self.discount[i]


class NStep:
    """Per environment, the last n transitions; emits n-step transitions as they complete and, at an
    episode's end, the shorter ones that bootstrap from the observation that ended it."""

    def __init__(self, num_envs, n, gamma):
        self.n, self.gamma = n, gamma
        self.window = [[] for _ in range(num_envs)]

    def push(self, obs, act, rew, next_obs, done):
        out = []
        for e in range(len(obs)):
            w = self.window[e]
            w.append((obs[e], act[e], rew[e]))
            if done[e]:
                while w:
                    out.append(self._emit(w, next_obs[e]))
                    w.pop(0)
            elif len(w) == self.n:
                out.append(self._emit(w, next_obs[e]))
                w.pop(0)
        return out

    def _emit(self, w, boot):
        ret = sum(self.gamma ** k * r for k, (_, _, r) in enumerate(w))
        # Episodes end only at the time limit or a solver failure: both bootstrap.
        return w[0][0], w[0][1], ret, boot, self.gamma ** len(w)


def store(replay, rows):
    if rows:
        o, a, r, b, d = map(np.asarray, zip(*rows))
        replay.add(o, a, r, b, d)


def evaluate(make_env, policy, episodes, seed):
    """Mean return and success rate of `policy(env, obs)` over `episodes` held-out episodes (one
    batch, one episode each)."""
    env = make_env(episodes, seed)
    obs, _ = env.reset(seed=seed)
    returns = np.zeros(episodes)
    for _ in range(env.episode_steps):
        obs, r, _, trunc, info = env.step(policy(env, obs))
        returns += r
    assert trunc.all()
    success = info["final_info"]["success"]
    env.close()
    return {"mean_return": float(returns.mean()), "success_rate": float(success.mean()),
            "mean_opening": float(info["final_info"]["opening"].mean())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--env-steps", type=int, default=48_000)
    ap.add_argument("--demo-episodes", type=int, default=32, help="scripted episodes kept in the replay")
    ap.add_argument("--demo-fraction", type=float, default=0.5, help="their share of each batch")
    ap.add_argument("--bc-weight", type=float, default=1.0)
    ap.add_argument("--no-q-filter", action="store_true", help="clone every demonstration row")
    ap.add_argument("--updates-per-step", type=float, default=0.5, help="gradient steps per environment step")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--hidden", type=int, nargs="+", default=[256, 256])
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--n-step", type=int, default=3)
    ap.add_argument("--tau", type=float, default=0.005)
    ap.add_argument("--learning-starts", type=int, default=2000, help="environment steps before updates")
    ap.add_argument("--eval-episodes", type=int, default=256)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--episode-steps", type=int, help="override the task's episode length")
    ap.add_argument("--threads", type=int, help="torch's threads")
    ap.add_argument("--out", help="a JSON file for the summary")
    ap.add_argument("--check-margin", type=float,
                    help="fail unless the trained mean return exceeds the untrained one's by this much")
    a = ap.parse_args(argv)
    t_start = time.perf_counter()
    if a.threads:
        torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    rng = np.random.default_rng(a.seed)
    config = None if a.episode_steps is None else {"task": {"episode_steps": a.episode_steps}}

    def make_env(n, seed):
        return VecEnv(n, config=config, seed=seed)

    env = make_env(a.envs, a.seed)
    obs_dim, act_dim = env.single_observation_space.shape[0], env.single_action_space.shape[0]
    actor, critic = Actor(obs_dim, act_dim, a.hidden), Critic(obs_dim, act_dim, a.hidden)
    target = Critic(obs_dim, act_dim, a.hidden)
    target.load_state_dict(critic.state_dict())
    log_alpha = torch.zeros(1, requires_grad=True)
    opt_actor = torch.optim.Adam(actor.parameters(), lr=a.lr)
    opt_critic = torch.optim.Adam(critic.parameters(), lr=a.lr)
    opt_alpha = torch.optim.Adam([log_alpha], lr=a.lr)

    def act_deterministic(_env, obs):
        with torch.no_grad():
            return actor.sample(torch.from_numpy(obs))[2].numpy()

    # The same held-out episodes for the untrained policy, the demonstration and the trained policy.
    eval_seed = a.seed + 1_000_000
    untrained = evaluate(make_env, act_deterministic, a.eval_episodes, eval_seed)
    demo = evaluate(make_env, lambda e, _obs: e.demo_actions(), a.eval_episodes, eval_seed)

    # The demonstrations: whole scripted episodes, kept for the run.
    demos = Replay(max(1, a.demo_episodes) * env.episode_steps, obs_dim, act_dim)
    demo_env = make_env(a.envs, a.seed + 2_000_000)
    obs, _ = demo_env.reset(seed=a.seed + 2_000_000)
    nstep = NStep(a.envs, a.n_step, a.gamma)
    episodes_done = 0
    while episodes_done < a.demo_episodes:
        act = demo_env.demo_actions()
        nxt, r, _, trunc, info = demo_env.step(act)
        boot = nxt.copy()
        if trunc.any():
            boot[trunc] = np.stack(info["final_obs"][trunc])
            episodes_done += int(trunc.sum())
        store(demos, nstep.push(obs, act, r, boot, trunc))
        obs = nxt
    demo_env.close()

    replay = Replay(max(a.env_steps, 1), obs_dim, act_dim)
    nstep = NStep(a.envs, a.n_step, a.gamma)
    obs, _ = env.reset(seed=a.seed)
    updates_owed, updates, steps = 0.0, 0, 0
    t_learn = 0.0
    while steps < a.env_steps:
        if steps < a.learning_starts:
            act = rng.uniform(-1, 1, (a.envs, act_dim)).astype(np.float32)
        else:
            with torch.no_grad():
                act = actor.sample(torch.from_numpy(obs))[0].numpy()
        nxt, r, _, trunc, info = env.step(act)
        boot = nxt.copy()
        if trunc.any():
            boot[trunc] = np.stack(info["final_obs"][trunc])
        store(replay, nstep.push(obs, act, r, boot, trunc))
        obs = nxt
        steps += a.envs
        if steps < a.learning_starts or replay.size == 0:
            continue
        updates_owed += a.updates_per_step * a.envs
        t0 = time.perf_counter()
        while updates_owed >= 1.0:
            updates_owed -= 1.0
            updates += 1
            n_demo = int(a.batch * a.demo_fraction) if demos.size else 0
            parts = [replay.sample(rng, a.batch - n_demo)] + ([demos.sample(rng, n_demo)] if n_demo else [])
            o, ac, ret, nx, disc = (torch.from_numpy(np.concatenate(x)) for x in zip(*parts))
            alpha = log_alpha.exp().detach()
            with torch.no_grad():
                na, nlogp, _ = actor.sample(nx)
                tq = torch.min(*target(nx, na)) - alpha * nlogp
                y = ret + disc * tq
            q1, q2 = critic(o, ac)
            loss_q = F.mse_loss(q1, y) + F.mse_loss(q2, y)
            opt_critic.zero_grad()
            loss_q.backward()
            opt_critic.step()

            pa, logp, mean_a = actor.sample(o)
            q_pi = torch.min(*critic(o, pa))
            loss_pi = (alpha * logp - q_pi).mean()
            if n_demo and a.bc_weight > 0:
                # Behaviour cloning on the demonstration rows where the critic rates the
                # demonstration's action above the policy's (the Q-filter), scaled to the critic's size.
                od, ad = o[-n_demo:], ac[-n_demo:]
                with torch.no_grad():
                    better = (torch.min(*critic(od, ad)) > q_pi[-n_demo:]).float()
                    if a.no_q_filter:
                        better = torch.ones_like(better)
                    scale = q_pi.abs().mean()
                bc = (((mean_a[-n_demo:] - ad) ** 2).sum(-1) * better).mean()
                loss_pi = loss_pi + a.bc_weight * scale * bc
            opt_actor.zero_grad()
            loss_pi.backward()
            opt_actor.step()

            loss_alpha = -(log_alpha * (logp.detach() - act_dim).mean())
            opt_alpha.zero_grad()
            loss_alpha.backward()
            opt_alpha.step()
            with torch.no_grad():
                for p, tp in zip(critic.parameters(), target.parameters()):
                    tp.mul_(1 - a.tau).add_(a.tau * p)
        t_learn += time.perf_counter() - t0
    env.close()

    trained = evaluate(make_env, act_deterministic, a.eval_episodes, eval_seed)
    result = {
        "env_steps": steps,
        "updates": updates,
        "envs": a.envs,
        "seed": a.seed,
        "eval_episodes": a.eval_episodes,
        "trained": trained,
        "untrained": untrained,
        "demonstration": demo,
        "wall_s": time.perf_counter() - t_start,
        "learning_s": t_learn,
        "torch_threads": torch.get_num_threads(),
    }
    text = json.dumps(result, indent=2)
    print(text)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text + "\n")
    if a.check_margin is not None:
        gain = trained["mean_return"] - untrained["mean_return"]
        if not gain >= a.check_margin:
            print(f"trained mean return {trained['mean_return']:.1f} beats the untrained "
                  f"{untrained['mean_return']:.1f} by {gain:.1f}, less than {a.check_margin}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
