//! SAC's pieces against independent computations: the three losses of one update recomputed by hand
//! (plain f64 code from the networks' weights), the soft target update, the direction of the
//! temperature update, the permanent demonstration part of the replay and the n-step folding. The hand
//! computation normalises a hidden layer itself where the network says it is layer-normed.

use burn::tensor::{Device, Tensor, TensorData};
use simtwin::backend::random::{Draws, Stream};
use simtwin::config::Config;
use simtwin::rl::networks::Mlp;
use simtwin::rl::replay::{Batch, NStep, Replay, StepTensors, TensorNStep, Transition};
use simtwin::rl::Sac;

const OBS: usize = 3;
const ACT: usize = 2;
const B: usize = 5;

fn device() -> Device {
    simtwin::rl::device::cpu_device()
}

fn host(t: Tensor<2>) -> Vec<f32> {
    t.into_data().try_into_vec().unwrap()
}

fn host1(t: Tensor<1>) -> f64 {
    t.into_data().try_into_vec::<f32>().unwrap()[0] as f64
}

fn tensor(v: &[f64], rows: usize, cols: usize, d: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v.iter().map(|x| *x as f32).collect::<Vec<f32>>(), [rows, cols]), d)
}

/// The layers of an MLP as f64 matrices `[d_in][d_out]` (burn's row layout: y = x W + b) and biases.
fn layers(m: &Mlp) -> Vec<(Vec<Vec<f64>>, Vec<f64>)> {
    m.layers
        .iter()
        .map(|l| {
            let w = l.weight.val();
            let [din, dout] = w.dims();
            let wv: Vec<f32> = w.into_data().try_into_vec().unwrap();
            let b: Vec<f32> = l.bias.as_ref().unwrap().val().into_data().try_into_vec().unwrap();
            (
                (0..din).map(|i| (0..dout).map(|j| wv[i * dout + j] as f64).collect()).collect(),
                b.iter().map(|x| *x as f64).collect(),
            )
        })
        .collect()
}

fn forward(ls: &[(Vec<Vec<f64>>, Vec<f64>)], x: &[f64], layer_norm: bool) -> Vec<f64> {
    let mut h = x.to_vec();
    for (i, (w, b)) in ls.iter().enumerate() {
        let mut y = b.clone();
        for (r, hr) in h.iter().enumerate() {
            for (j, yj) in y.iter_mut().enumerate() {
                *yj += hr * w[r][j];
            }
        }
        if i + 1 < ls.len() {
            if layer_norm {
                let mean = y.iter().sum::<f64>() / y.len() as f64;
                let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / y.len() as f64;
                y.iter_mut().for_each(|v| *v = (*v - mean) / (var + 1e-5).sqrt());
            }
            y.iter_mut().for_each(|v| *v = v.max(0.0));
        }
        h = y;
    }
    h
}

/// (action, log pi, tanh(mean)) of the actor for one observation and one noise vector, by hand.
fn actor_by_hand(sac: &Sac, obs: &[f64], noise: &[f64]) -> (Vec<f64>, f64, Vec<f64>) {
    let out = forward(&layers(&sac.actor.body), obs, sac.actor.body.layer_norm);
    let (lo, hi) = (sac.cfg.log_std_min, sac.cfg.log_std_max);
    let mut action = vec![0.0; ACT];
    let mut log_prob = 0.0;
    for j in 0..ACT {
        let log_std = (out[ACT + j].tanh() + 1.0) * 0.5 * (hi - lo) + lo;
        let pre = out[j] + log_std.exp() * noise[j];
        action[j] = pre.tanh();
        log_prob +=
            -0.5 * noise[j] * noise[j] - log_std - 0.5 * (2.0 * std::f64::consts::PI).ln() - (1.0 - pre.tanh().powi(2)).ln();
    }
    (action, log_prob, (0..ACT).map(|j| out[j].tanh()).collect())
}

fn q_by_hand(m: &Mlp, obs: &[f64], act: &[f64]) -> f64 {
    let x: Vec<f64> = obs.iter().chain(act).copied().collect();
    forward(&layers(m), &x, m.layer_norm)[0]
}

struct HostBatch {
    obs: Vec<f64>,
    action: Vec<f64>,
    ret: Vec<f64>,
    next_obs: Vec<f64>,
    discount: Vec<f64>,
    demo: Vec<f64>,
}

fn random_batch(seed: u64) -> HostBatch {
    let mut r = Draws::new(seed, 0, 0, Stream::Test);
    let mut u = |n: usize, lo: f64, hi: f64| (0..n).map(|_| lo + (hi - lo) * r.uniform() as f64).collect::<Vec<f64>>();
    HostBatch {
        obs: u(B * OBS, -1.0, 1.0),
        action: u(B * ACT, -0.9, 0.9),
        ret: u(B, -2.0, 2.0),
        next_obs: u(B * OBS, -1.0, 1.0),
        discount: vec![0.99, 0.99, 0.0, 0.9801, 0.99],
        demo: vec![1.0, 0.0, 1.0, 1.0, 0.0],
    }
}

fn device_batch(h: &HostBatch, d: &Device) -> Batch {
    Batch {
        obs: tensor(&h.obs, B, OBS, d),
        action: tensor(&h.action, B, ACT, d),
        ret: tensor(&h.ret, B, 1, d),
        next_obs: tensor(&h.next_obs, B, OBS, d),
        discount: tensor(&h.discount, B, 1, d),
        demo: tensor(&h.demo, B, 1, d),
    }
}

fn tiny_sac(bc_weight: f64, critic_layer_norm: bool) -> Sac {
    let mut cfg = Config::default_embedded().sac;
    cfg.hidden = vec![4, 3];
    cfg.critic_layer_norm = critic_layer_norm;
    cfg.initial_alpha = 0.3;
    cfg.demo.bc_weight = bc_weight;
    Sac::new(&cfg, OBS, ACT, &device(), 7)
}

fn normals(n: usize, seed: u64) -> Vec<f64> {
    simtwin::rl::sac::normals(seed, Stream::Test, 0, n).iter().map(|x| *x as f64).collect()
}

#[test]
fn the_three_losses_match_a_hand_computation() {
    for (q_filter, layer_norm) in [(true, false), (false, false), (true, true)] {
        the_three_losses_match_a_hand_computation_with(q_filter, layer_norm);
    }
}

fn the_three_losses_match_a_hand_computation_with(q_filter: bool, layer_norm: bool) {
    let mut sac = tiny_sac(0.5, layer_norm);
    sac.cfg.demo.q_filter = q_filter;
    assert_eq!(sac.critic.q1.layer_norm, layer_norm);
    let d = sac.device.clone();
    let h = random_batch(1);
    let b = device_batch(&h, &d);
    let (next_noise, noise) = (normals(B * ACT, 11), normals(B * ACT, 12));
    let alpha = 0.3f64;

    let (critic_loss, q_data) = sac.critic_loss(&b, tensor(&next_noise, B, ACT, &d));
    let (actor_loss, log_prob, bc) = sac.actor_loss(&b, tensor(&noise, B, ACT, &d), q_data.clone());
    let alpha_loss = sac.alpha_loss(log_prob.clone());

    let (mut c_ref, mut a_ref, mut al_ref, mut bc_sum, mut bc_rows, mut q_abs) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..B {
        let o = &h.obs[i * OBS..(i + 1) * OBS];
        let no = &h.next_obs[i * OBS..(i + 1) * OBS];
        let a = &h.action[i * ACT..(i + 1) * ACT];
        let (na, nlp, _) = actor_by_hand(&sac, no, &next_noise[i * ACT..(i + 1) * ACT]);
        let v = q_by_hand(&sac.target.q1, no, &na).min(q_by_hand(&sac.target.q2, no, &na)) - alpha * nlp;
        let y = h.ret[i] + h.discount[i] * v;
        let (q1, q2) = (q_by_hand(&sac.critic.q1, o, a), q_by_hand(&sac.critic.q2, o, a));
        c_ref += ((q1 - y).powi(2) + (q2 - y).powi(2)) / B as f64;
        let (pa, lp, mean) = actor_by_hand(&sac, o, &noise[i * ACT..(i + 1) * ACT]);
        let q_pi = q_by_hand(&sac.critic.q1, o, &pa).min(q_by_hand(&sac.critic.q2, o, &pa));
        a_ref += (alpha * lp - q_pi) / B as f64;
        q_abs += q_pi.abs() / B as f64;
        if h.demo[i] > 0.0 && (!q_filter || q1.min(q2) > q_pi) {
            bc_sum += (0..ACT).map(|j| (mean[j] - a[j]).powi(2)).sum::<f64>();
            bc_rows += 1.0;
        }
        al_ref += -(alpha.ln() * (lp + sac.target_entropy)) / B as f64;
    }
    let bc_ref = bc_sum / f64::max(bc_rows, 1.0);
    a_ref += 0.5 * q_abs * bc_ref;

    let close = |name: &str, got: f64, want: f64| {
        assert!((got - want).abs() <= 1e-4 * (1.0 + want.abs()), "{name}: burn {got}, by hand {want}");
    };
    let close =
        |name: &str, got: f64, want: f64| close(&format!("{name} (q_filter {q_filter}, layer norm {layer_norm})"), got, want);
    close("critic loss", host1(critic_loss), c_ref);
    close("behaviour cloning term", host1(bc), bc_ref);
    close("actor loss", host1(actor_loss), a_ref);
    close("temperature loss", host1(alpha_loss), al_ref);
    // The hand computation must exercise both branches of the Q filter for the check to mean something.
    let demo_rows = h.demo.iter().filter(|d| **d > 0.0).count() as f64;
    match q_filter {
        true => assert!(
            bc_rows >= 1.0 && bc_rows < demo_rows,
            "{bc_rows} of {demo_rows} demonstration rows passed the Q filter; choose another batch"
        ),
        false => assert_eq!(bc_rows, demo_rows),
    }
}

#[test]
fn the_target_moves_toward_the_critic_by_tau() {
    let mut sac = tiny_sac(0.0, true);
    let d = sac.device.clone();
    let tau = sac.cfg.tau;
    let before: Vec<Vec<f32>> = sac.target.q1.layers.iter().map(|l| host(l.weight.val())).collect();
    let b = device_batch(&random_batch(2), &d);
    sac.update(&b, 0);
    for (i, l) in sac.target.q1.layers.iter().enumerate() {
        let after = host(l.weight.val());
        let critic = host(sac.critic.q1.layers[i].weight.val());
        for ((a, b0), c) in after.iter().zip(&before[i]).zip(&critic) {
            let want = tau as f32 * c + (1.0 - tau as f32) * b0;
            assert!((a - want).abs() < 1e-6, "layer {i}: target {a}, expected {want}");
        }
    }
    // And it is not simply the critic (tau < 1 keeps most of the old target), and it stays layer-normed.
    assert!(tau < 1.0 && before[0] != host(sac.critic.q1.layers[0].weight.val()));
    assert!(sac.target.q1.layer_norm && sac.target.q2.layer_norm);
}

#[test]
fn the_temperature_rises_when_entropy_is_below_target_and_falls_above() {
    for (target_entropy, should_rise) in [(50.0, true), (-50.0, false)] {
        let mut sac = tiny_sac(0.0, false);
        sac.target_entropy = target_entropy;
        let d = sac.device.clone();
        let b = device_batch(&random_batch(3), &d);
        let before = host1(sac.temperature.log_alpha.val()).exp();
        let l = sac.update(&b, 0);
        let after = host1(l.alpha_value);
        assert!((after > before) == should_rise, "target entropy {target_entropy}: alpha {before} -> {after}");
    }
}

fn transition(i: usize) -> Transition {
    let x = i as f32;
    Transition { obs: vec![x; OBS], action: vec![-x; ACT], ret: x, next_obs: vec![x + 0.5; OBS], discount: 0.99 }
}

#[test]
fn the_demonstration_part_is_never_evicted() {
    let d = device();
    let mut replay = Replay::new(&d, OBS, ACT, 10, Some(0.5), 3);
    let demo: Vec<Transition> = (1000..1005).map(transition).collect();
    replay.set_demonstrations(&demo);
    for chunk in (0..95).collect::<Vec<_>>().chunks(7) {
        replay.push(&chunk.iter().map(|i| transition(*i)).collect::<Vec<_>>());
    }
    let (d_part, agent, _) = replay.snapshot().unwrap();
    assert_eq!(d_part, demo, "the demonstration part changed");
    assert_eq!(agent.len(), 10);
    // The ring holds the newest ten agent transitions.
    let mut kept: Vec<i64> = agent.iter().map(|t| t.ret as i64).collect();
    kept.sort();
    assert_eq!(kept, (85..95).collect::<Vec<i64>>());
    // Half of each batch comes from the demonstration, and those rows are demonstration rows.
    for draw in 0..20 {
        let b = replay.sample(8, draw);
        let ret = host(b.ret);
        let mask = host(b.demo);
        for (r, m) in ret.iter().zip(&mask) {
            assert_eq!(*r >= 1000.0, *m == 1.0, "row with return {r} marked {m}");
        }
        assert_eq!(mask.iter().filter(|m| **m == 1.0).count(), 4);
    }
    // Uniform sampling (the paper) draws demonstrations in proportion to their share: 5 of 15.
    let uniform = {
        let mut r = Replay::new(&d, OBS, ACT, 10, None, 3);
        r.set_demonstrations(&demo);
        r.push(&(0..10).map(transition).collect::<Vec<_>>());
        r
    };
    let demo_rows: usize = (0..200).map(|draw| uniform.indices(30, draw).0.len()).sum();
    let share = demo_rows as f64 / 6000.0;
    assert!((share - 1.0 / 3.0).abs() < 0.03, "demonstration share {share}, expected 1/3");
}

#[test]
fn n_step_returns_fold_rewards_and_stop_at_episode_ends() {
    let mut ns = NStep::new(1, 3, 0.5);
    let o = |x: f32| vec![x; OBS];
    let a = vec![0.0; ACT];
    let mut out = Vec::new();
    for t in 0..5 {
        out.extend(ns.step(0, &o(t as f32), &a, (t + 1) as f32, &o(t as f32 + 1.0), false));
    }
    // Steps 0..=2 complete at t = 2, 1..=3 at t = 3, 2..=4 at t = 4.
    assert_eq!(out.len(), 3);
    assert_eq!(out[0].ret, 1.0 + 0.5 * 2.0 + 0.25 * 3.0);
    assert_eq!(out[0].next_obs, o(3.0));
    assert_eq!(out[0].discount, 0.125);
    // The episode ends at step 5: its successor is unseen, so step 5 is dropped and the waiting steps
    // 3 and 4 bootstrap from the observation of step 5 with horizons 2 and 1.
    let tail = ns.step(0, &o(5.0), &a, 6.0, &o(100.0), true);
    assert_eq!(tail.len(), 2);
    assert_eq!((tail[0].obs[0], tail[0].ret, tail[0].discount), (3.0, 4.0 + 0.5 * 5.0, 0.25));
    assert_eq!((tail[1].obs[0], tail[1].ret, tail[1].discount), (4.0, 5.0, 0.5));
    assert!(tail.iter().all(|t| t.next_obs == o(5.0)));
    // And the next episode starts with an empty window.
    assert!(ns.step(0, &o(0.0), &a, 1.0, &o(1.0), false).is_empty());
}

/// The device-resident loop's fold against a direct scan of the same steps: per environment and step,
/// the rewards up to the first episode end (inclusive) or n, the successor of the last step summed and
/// gamma to the number of steps, with episodes ending at random in each environment.
#[test]
fn the_tensor_n_step_fold_matches_a_direct_scan() {
    let d = device();
    let (envs, steps, n, gamma) = (5usize, 14usize, 3usize, 0.9f64);
    let mut rng = Draws::new(11, 0, 0, Stream::Explore);
    let mut u = || rng.uniform() as f64;
    // Per step and environment: obs, action, reward, done, successor.
    let obs: Vec<Vec<Vec<f64>>> = (0..steps).map(|_| (0..envs).map(|_| (0..OBS).map(|_| u()).collect()).collect()).collect();
    let act: Vec<Vec<Vec<f64>>> = (0..steps).map(|_| (0..envs).map(|_| (0..ACT).map(|_| u()).collect()).collect()).collect();
    let rew: Vec<Vec<f64>> = (0..steps).map(|_| (0..envs).map(|_| u() - 0.5).collect()).collect();
    let done: Vec<Vec<bool>> = (0..steps).map(|_| (0..envs).map(|_| u() < 0.25).collect()).collect();
    let succ: Vec<Vec<Vec<f64>>> = (0..steps).map(|_| (0..envs).map(|_| (0..OBS).map(|_| u()).collect()).collect()).collect();
    let flat = |v: &Vec<Vec<f64>>| v.iter().flatten().copied().collect::<Vec<f64>>();
    let mut fold = TensorNStep::new(n, gamma);
    let mut rows = Vec::new();
    for t in 0..steps {
        let col = |v: &Vec<f64>| tensor(v, envs, 1, &d);
        let step = StepTensors {
            obs: tensor(&flat(&obs[t]), envs, OBS, &d),
            action: tensor(&flat(&act[t]), envs, ACT, &d),
            reward: col(&rew[t]),
            done: col(&done[t].iter().map(|b| *b as u8 as f64).collect()),
            successor: tensor(&flat(&succ[t]), envs, OBS, &d),
        };
        match fold.step(step) {
            None => assert!(t + 1 < n, "no transition at step {t}"),
            Some(r) => rows.push(host(r)),
        }
    }
    assert_eq!(rows.len(), steps - n + 1);
    let w = 2 * OBS + ACT + 2;
    let mut worst = 0.0f64;
    for (s, r) in rows.iter().enumerate() {
        for e in 0..envs {
            let (mut ret, mut g, mut j) = (0.0, 1.0, 0);
            loop {
                ret += g * rew[s + j][e];
                g *= gamma;
                if done[s + j][e] || j + 1 == n {
                    break;
                }
                j += 1;
            }
            let mut want = obs[s][e].clone();
            want.extend(&act[s][e]);
            want.push(ret);
            want.extend(&succ[s + j][e]);
            want.push(g);
            let got = &r[e * w..(e + 1) * w];
            for (a, b) in got.iter().zip(&want) {
                worst = worst.max((*a as f64 - b).abs());
            }
        }
    }
    assert!(worst < 1e-5, "the fold differs from the scan by {worst}");
}

/// Batches drawn on the device come only from stored rows, the configured share from the
/// demonstration part and marked so.
#[test]
fn device_batches_draw_stored_rows_with_the_demonstration_share() {
    let d = device();
    let mut replay = Replay::new(&d, OBS, ACT, 10, Some(0.5), 3);
    replay.set_demonstrations(&(1000..1005).map(transition).collect::<Vec<_>>());
    // Three rows in a ring of ten: the seven empty rows must never be drawn.
    replay.push(&(1..4).map(transition).collect::<Vec<_>>());
    let mut seen = std::collections::BTreeSet::new();
    for _ in 0..30 {
        let b = replay.sample_on_device(8);
        let (ret, mask) = (host(b.ret), host(b.demo));
        assert_eq!(mask.iter().filter(|m| **m == 1.0).count(), 4);
        for (r, m) in ret.iter().zip(&mask) {
            assert!((1.0..4.0).contains(r) || (1000.0..1005.0).contains(r), "row with return {r} was never stored");
            assert_eq!(*r >= 1000.0, *m == 1.0, "row with return {r} marked {m}");
            seen.insert(*r as i64);
        }
    }
    assert_eq!(seen.len(), 8, "30 batches drew only the rows {seen:?} of the 8 stored");
    // Without a share, the parts are drawn in proportion to what they hold: 5 of 8 here.
    let mut uniform = Replay::new(&d, OBS, ACT, 10, None, 3);
    uniform.set_demonstrations(&(1000..1005).map(transition).collect::<Vec<_>>());
    uniform.push(&(1..4).map(transition).collect::<Vec<_>>());
    let mask = host(uniform.sample_on_device(16).demo);
    assert_eq!(mask.iter().filter(|m| **m == 1.0).count(), 10);
}

#[test]
fn with_a_policy_delay_the_actor_and_temperature_learn_on_every_second_update_only() {
    let mut sac = tiny_sac(1.0, false);
    sac.cfg.policy_delay = 2;
    let d = sac.device.clone();
    let actor = |s: &Sac| s.actor.body.layers.iter().map(|l| host(l.weight.val())).collect::<Vec<_>>();
    let critic = |s: &Sac| host(s.critic.q1.layers[0].weight.val());
    let alpha = |s: &Sac| host1(s.temperature.log_alpha.val());
    for draw in 0..4u64 {
        let (a0, c0, t0) = (actor(&sac), critic(&sac), alpha(&sac));
        sac.update(&device_batch(&random_batch(10 + draw), &d), draw);
        assert_ne!(critic(&sac), c0, "update {draw}: the critic learns at every update");
        let learned = draw % 2 == 0;
        assert_eq!(actor(&sac) != a0, learned, "update {draw}: actor learned {}", !learned);
        assert_eq!(alpha(&sac) != t0, learned, "update {draw}: temperature learned {}", !learned);
    }
}

#[test]
fn the_policy_average_moves_toward_the_actor_by_its_tau_and_is_what_evaluation_uses() {
    let mut sac = tiny_sac(1.0, false);
    sac.cfg.policy_average_tau = 0.25;
    sac.actor_average = Some(sac.actor.clone());
    let d = sac.device.clone();
    let weights = |a: &simtwin::rl::networks::Actor| a.body.layers.iter().map(|l| host(l.weight.val())).collect::<Vec<_>>();
    let before = weights(&sac.actor);
    sac.update(&device_batch(&random_batch(4), &d), 0);
    let (actor, average) = (weights(&sac.actor), weights(sac.actor_average.as_ref().unwrap()));
    assert_ne!(actor, before, "the actor learned");
    for ((a, b0), m) in actor.iter().flatten().zip(before.iter().flatten()).zip(average.iter().flatten()) {
        let want = 0.25 * a + 0.75 * b0;
        assert!((m - want).abs() < 1e-6, "average {m}, expected {want}");
    }
    assert_eq!(weights(sac.policy()), average);
    sac.actor_average = None;
    assert_eq!(weights(sac.policy()), actor, "without an average the policy is the actor");
}

/// The stopping rule: `stop_after` evaluations in a row at `stop_at_success` or more, not fewer, not
/// with one below in between; absent, never.
#[test]
fn training_stops_only_after_enough_good_evaluations_in_a_row() {
    let cfg = Config::default_embedded();
    let eval = &cfg.sac.eval;
    let (target, k) = (eval.stop_at_success.expect("the default stops on success"), eval.stop_after);
    assert!(k >= 2, "one evaluation of 64 episodes is within chance of a worse policy");
    let good = vec![target; k];
    assert!(eval.solved(&good));
    assert!(!eval.solved(&good[1..]), "fewer than {k} evaluations");
    let mut broken = good.clone();
    broken[k / 2] = target - 0.01;
    assert!(!eval.solved(&broken), "one below the target in between");
    let mut late = vec![0.0, 0.5];
    late.extend(&good);
    assert!(eval.solved(&late), "only the last {k} count");
    let off = simtwin::rl::config::EvalConfig { stop_at_success: None, ..eval.clone() };
    assert!(!off.solved(&good), "without a target training runs to its budget");
}
