//! The open-cabinet task: configuration errors, randomisation statistics, observations, reward terms,
//! abstract states along the demonstration, the demonstration's success rate under randomisation, bad
//! actions, and the task on the GPU engine against the CPU engine.

mod common;

use simtwin::backend::{AdapterKind, BackendKind};
use simtwin::config::Config;
use simtwin::task::abstract_state::AbstractState;
use simtwin::task::config::{NonFinite, Preset};
use simtwin::task::randomization::randomize;
use simtwin::task::CabinetEnv;

fn cfg() -> Config {
    Config::default_embedded()
}

#[test]
fn unknown_config_keys_name_the_key_and_the_file() {
    let text = simtwin::config::DEFAULT_TOML.replace("success_opening = 0.3", "sucess_opening = 0.3");
    let err = Config::parse(&text, "my.toml").unwrap_err().to_string();
    assert!(err.contains("my.toml") && err.contains("sucess_opening"), "{err}");
    let text = simtwin::config::DEFAULT_TOML.replace("preset = \"released\"", "preset = \"relased\"");
    let err = Config::parse(&text, "my.toml").unwrap_err().to_string();
    assert!(err.contains("my.toml") && err.contains("relased"), "{err}");
}

/// `--set KEY=VALUE` overrides change exactly the fields named; a key the configuration lacks, or a
/// value its field cannot take, is refused with the key.
#[test]
fn overrides_change_the_named_fields_and_refuse_unknown_ones() {
    let set = |o: &[&str]| Config::load_with(None, &o.iter().map(|s| s.to_string()).collect::<Vec<_>>());
    let c = set(&["task.episode_steps=100", "sac.hidden=[64, 64]", "sac.paper.batch_size = 32"]).unwrap();
    let d = cfg();
    assert_eq!((c.task.episode_steps, c.sac.hidden.clone(), c.sac.paper.batch_size), (100, vec![64, 64], 32));
    assert_ne!((d.task.episode_steps, d.sac.paper.batch_size), (100, 32), "the overrides must change something");
    assert_eq!((c.sac.gamma, c.sac.large.envs, c.task.action_speed), (d.sac.gamma, d.sac.large.envs, d.task.action_speed));
    let err = set(&["task.episode_step=100"]).unwrap_err().to_string();
    assert!(err.contains("task.episode_step") && err.contains("episode_steps"), "{err}");
    let err = set(&["tsk.episode_steps=100"]).unwrap_err().to_string();
    assert!(err.contains("[tsk]"), "{err}");
    let err = set(&["task.episode_steps=many"]).unwrap_err().to_string();
    assert!(err.contains("episode_steps") && err.contains("--set"), "{err}");
    let err = set(&["task.episode_steps"]).unwrap_err().to_string();
    assert!(err.contains("KEY=VALUE"), "{err}");
}

#[test]
fn randomisation_has_the_configured_means_and_spreads() {
    let c = cfg();
    let (scene, nominal) = c.model.build().unwrap();
    let r = &c.task.randomization;
    let n = 4000;
    let draws: Vec<_> = (0..n).map(|e| randomize(&scene, &nominal, r, 11, e, 3)).collect();
    let stats = |f: &dyn Fn(&simtwin::physics::Params<f32>) -> f32| {
        let v: Vec<f64> = draws.iter().map(|p| f(p) as f64).collect();
        let m = v.iter().sum::<f64>() / n as f64;
        let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        (m, s)
    };
    let d = scene.drawer_dof;
    let drawer_body = scene.tree.dofs[d].body;
    let shoulder = scene.tree.dofs[scene.arm_dofs[0]].body;
    let checks: Vec<(&str, (f64, f64), f64, f64)> = vec![
        ("cabinet x", stats(&|p| p.cabinet_base[0] - nominal.cabinet_base[0]), 0.0, 0.05),
        ("cabinet y", stats(&|p| p.cabinet_base[1] - nominal.cabinet_base[1]), 0.0, 0.05),
        ("cabinet z", stats(&|p| p.cabinet_base[2] - nominal.cabinet_base[2]), 0.0, 0.0),
        ("shoulder inertia", stats(&|p| p.inertia_scale[shoulder]), 1.0, 0.15),
        ("baxter damping", stats(&|p| p.damping[0] / nominal.damping[0]), 1.0, 0.15),
        ("drawer damping", stats(&|p| p.damping[d] / nominal.damping[d]), 1.0, 0.15),
        ("contact friction", stats(&|p| p.contact.friction / nominal.contact.friction), 1.0, 0.15),
        ("drawer mass", stats(&|p| p.mass_scale[drawer_body]), 1.0, 0.15),
    ];
    for (name, (m, s), mean, std) in checks {
        // Standard errors at n = 4000: 0.016 std for the mean, about 0.011 std for the spread.
        assert!((m - mean).abs() < 0.05 * std.max(0.01) + 4.0 * std / (n as f64).sqrt(), "{name}: mean {m}, expected {mean}");
        assert!((s - std).abs() < 0.05 * std + 1e-6, "{name}: spread {s}, expected {std}");
    }
    // The cabinet's own body is not the drawer: its mass scale stays 1; one switch turns all off.
    let mut off = r.clone();
    off.enabled = false;
    let p = randomize(&scene, &nominal, &off, 11, 0, 3);
    assert_eq!(p.cabinet_base, nominal.cabinet_base);
    assert_eq!(p.damping, nominal.damping);
    // Same key, same draw; another episode, another draw.
    assert_eq!(randomize(&scene, &nominal, r, 11, 5, 3).cabinet_base, draws[5].cabinet_base);
    assert_ne!(randomize(&scene, &nominal, r, 11, 5, 4).cabinet_base, draws[5].cabinet_base);
}

#[test]
fn observations_have_the_documented_layout() {
    for preset in [Preset::Released, Preset::Paper] {
        let mut c = cfg();
        c.task.preset = preset;
        c.task.observation_noise = 0.0;
        c.task.randomization.enabled = false;
        let mut env = CabinetEnv::new(&c.model, &c.task, BackendKind::Cpu, AdapterKind::Hardware, 2, 0).unwrap();
        let obs = env.reset_all().unwrap();
        let f = env.last_features[0];
        match preset {
            Preset::Released => {
                assert_eq!(env.action_dim(), 8);
                assert!(obs[0][..9].iter().all(|v| (-1.0..=1.0).contains(v)), "scaled joints {:?}", &obs[0][..9]);
                // The gripper starts open: the left finger at the top of its range, the mirrored right
                // finger (range -0.0208..0) at the bottom of its own.
                assert!((obs[0][7] - 1.0).abs() < 1e-5 && (obs[0][8] + 1.0).abs() < 1e-5, "{:?}", &obs[0][7..9]);
                let d = f.base.rot.tmul_vec(f.handle_point - f.grasp_point);
                assert!((obs[0][9] - d.x).abs() < 1e-6 && (obs[0][11] - d.z).abs() < 1e-6);
            }
            Preset::Paper => {
                assert_eq!(env.action_dim(), 6);
                let h = f.base.inv_point(f.handle_point);
                assert!((obs[0][6] - h.x).abs() < 1e-6 && (obs[0][8] - h.z).abs() < 1e-6);
                // The robot faces the cabinet: the handle is in front of the base (+x) and about 1.05 m away.
                assert!(h.x > 0.9 && h.x < 1.2, "handle at {h:?} in the base frame");
            }
        }
        assert_eq!(obs[0][15], 0.0, "the drawer starts closed");
    }
}

/// What [`demo_run`] saw of environment 0 at each step, and every finished episode.
struct DemoRun {
    states: Vec<AbstractState>,
    obs: Vec<Vec<f32>>,
    /// The observation that ended the episode where one ended, else the same as `obs`.
    final_obs: Vec<Vec<f32>>,
    rewards: Vec<f32>,
    ends: Vec<simtwin::task::EpisodeStats>,
    opening: f32,
}

/// Runs `steps` control steps of the demonstration on two environments (episodes end and restart on
/// their own).
fn demo_run(c: &Config, backend: BackendKind, adapter: AdapterKind, steps: usize) -> DemoRun {
    let mut env = CabinetEnv::new(&c.model, &c.task, backend, adapter, 2, 7).unwrap();
    let mut run = DemoRun {
        states: Vec::new(),
        obs: Vec::new(),
        final_obs: Vec::new(),
        rewards: Vec::new(),
        ends: Vec::new(),
        opening: 0.0,
    };
    for _ in 0..steps {
        let a = env.demo_actions().unwrap();
        let out = env.step(&a).unwrap();
        run.states.push(out.info[0].abstract_state);
        run.obs.push(out.obs[0].to_vec());
        run.final_obs.push(out.final_obs[0].to_vec());
        run.rewards.push(out.reward[0]);
        run.ends.extend(out.info.iter().filter_map(|i| i.episode_end));
    }
    run.opening = env.last_features[0].opening;
    run
}

fn demo_episode(c: &Config, backend: BackendKind, adapter: AdapterKind) -> (Vec<AbstractState>, Vec<Vec<f32>>, Vec<f32>, f32) {
    let r = demo_run(c, backend, adapter, c.task.episode_steps - 1);
    (r.states, r.obs, r.rewards, r.opening)
}

#[test]
fn the_demonstration_passes_through_the_abstract_states_in_order() {
    let (states, _, rewards, opening) = demo_episode(&cfg(), BackendKind::Cpu, AdapterKind::Hardware);
    let first = |s| states.iter().position(|x| *x == s);
    let (g, p) =
        (first(AbstractState::Grasping).expect("never grasped"), first(AbstractState::PullingBack).expect("never pulled"));
    assert!(states[0] == AbstractState::NotGrasping && g < p, "states: grasp at {g}, pull at {p}");
    assert!(opening > 0.3, "opened {opening} m");
    // The reward rises as the drawer opens (the opening term and the bonus ladder).
    assert!(rewards[p + 100] > rewards[g] + 2.0, "reward at grasp {} vs pulling {}", rewards[g], rewards[p + 100]);
}

#[test]
fn the_demonstration_opens_the_drawer_in_95_percent_of_randomised_episodes() {
    let c = cfg();
    assert!(c.task.randomization.enabled);
    let episodes = 400;
    let mut env = CabinetEnv::new(&c.model, &c.task, BackendKind::Cpu, AdapterKind::Hardware, 200, 3).unwrap();
    let stats = simtwin::cli::eval::evaluate_demo(&mut env, episodes).unwrap();
    let e = simtwin::cli::eval::summarize("demo", env.describe(), &stats).means;
    eprintln!(
        "demonstration: {:.1}% of {} randomised episodes, mean opening {:.3} m",
        100.0 * e.success_rate,
        e.episodes,
        e.mean_opening
    );
    assert_eq!(e.episodes, episodes);
    assert_eq!(e.solver_failures, 0);
    // With 400 episodes a true rate of 95% would show below 97% with probability ~0.97: pass at 96.5%
    // so that the claim "95% or more" is honest.
    assert!(e.success_rate >= 0.965, "the demonstration opened {:.1}% of drawers", 100.0 * e.success_rate);
}

#[test]
fn bad_actions_are_named_or_counted() {
    let mut c = cfg();
    let mut env = CabinetEnv::new(&c.model, &c.task, BackendKind::Cpu, AdapterKind::Hardware, 3, 0).unwrap();
    let mut a = vec![0.0f32; 3 * 8];
    a[2 * 8 + 5] = f32::NAN;
    let err = env.step(&a).err().expect("a NaN action must be an error").to_string();
    assert!(err.contains("environment 2") && err.contains("component 5"), "{err}");
    let err = env.step(&[0.0; 7]).err().expect("a wrong shape must be an error").to_string();
    assert!(err.contains("3 environments x 8"), "{err}");
    c.task.non_finite_actions = NonFinite::Zero;
    let mut env = CabinetEnv::new(&c.model, &c.task, BackendKind::Cpu, AdapterKind::Hardware, 3, 0).unwrap();
    env.step(&a).unwrap();
    assert_eq!(env.replaced_actions, 1);
}

#[test]
fn the_task_on_the_gpu_engine_matches_the_cpu_engine() {
    if common::software().is_none() {
        return;
    }
    let mut c = cfg();
    // Long enough to grasp and pull, short enough that an episode ends, is scored and restarts with a
    // fresh randomisation drawn on the device.
    c.task.episode_steps = 240;
    let steps = 250;
    let cpu = demo_run(&c, BackendKind::Cpu, AdapterKind::Hardware, steps);
    let gpu = demo_run(&c, BackendKind::Gpu, AdapterKind::Software, steps);
    let (sc, rc, ec) = (&cpu.states, &cpu.rewards, &cpu.ends);
    let (sg, rg, eg) = (&gpu.states, &gpu.rewards, &gpu.ends);
    let mismatched = sc.iter().zip(sg).filter(|(a, b)| a != b).count();
    let worst = |a: &[Vec<f32>], b: &[Vec<f32>]| {
        a.iter().zip(b).flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs())).fold(0.0f32, f32::max)
    };
    let worst_obs = worst(&cpu.obs, &gpu.obs).max(worst(&cpu.final_obs, &gpu.final_obs));
    // At the episode's end the final observation is the pull's last, not the next episode's first.
    let end = c.task.episode_steps - 1;
    assert!(worst(&cpu.final_obs[end..=end], &cpu.obs[end..=end]) > 1e-3, "the final observation is the reset one");
    let worst_reward = rc.iter().zip(rg).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    eprintln!(
        "task parity: {mismatched} abstract-state mismatches, worst observation {worst_obs:.2e}, worst reward {worst_reward:.2e}"
    );
    assert!(sc.contains(&AbstractState::PullingBack), "the demonstration must reach the pull within the test");
    // A contact can switch one step earlier on one backend; allow one such step per switch.
    assert!(mismatched <= 3, "{mismatched} steps with different abstract states");
    assert!(worst_obs < 2e-3, "observations differ by {worst_obs}");
    assert!(worst_reward < 0.05, "rewards differ by {worst_reward}");
    assert_eq!(ec.len(), 2, "both environments end one episode");
    assert_eq!(ec.len(), eg.len());
    for (a, b) in ec.iter().zip(eg) {
        assert_eq!((a.env, a.episode, a.success), (b.env, b.episode, b.success));
        assert!((a.episode_return - b.episode_return).abs() < 0.5 && (a.opening - b.opening).abs() < 1e-3, "{a:?} vs {b:?}");
    }
}

/// What a control step on the GPU engine moves between host and device is counted where it crosses:
/// today the actions go up and the observations, rewards and done flags come back every step (one
/// upload, one read-back, two submissions), so that a device-resident loop can show what it saves.
/// Nothing is counted on the CPU engine.
#[test]
fn the_traffic_of_a_device_step_is_counted() {
    if common::software().is_none() {
        return;
    }
    let c = cfg();
    let envs = 4;
    let mut env = CabinetEnv::new(&c.model, &c.task, BackendKind::Gpu, AdapterKind::Software, envs, 0).unwrap();
    env.reset_all().unwrap();
    let k = env.action_dim();
    let before = env.traffic().expect("the GPU engine counts its traffic");
    let steps = 3;
    for _ in 0..steps {
        env.step(&vec![0.0; envs * k]).unwrap();
    }
    let moved = env.traffic().unwrap().since(&before);
    eprintln!("{steps} device steps of {envs} environments: {moved:?}");
    assert_eq!(moved.uploads, steps);
    assert_eq!(moved.uploaded_bytes, steps * (envs * k * 4) as u64);
    assert_eq!(moved.read_backs, steps);
    assert_eq!(moved.read_back_bytes, steps * (envs * simtwin::task::gpu::O_WORDS * 4) as u64);
    assert_eq!(moved.submissions, 2 * steps);
    let cpu = CabinetEnv::new(&c.model, &c.task, BackendKind::Cpu, AdapterKind::Hardware, envs, 0).unwrap();
    assert!(cpu.traffic().is_none());
}

/// A resident step (actions from, and outputs into, buffers of another user of the device: the
/// device-resident training loop) computes what the host-mediated step computes, bit for bit, and
/// moves nothing between host and device: one submission, no upload, no read-back.
#[test]
fn a_resident_step_matches_the_host_step_and_crosses_nothing() {
    if common::software().is_none() {
        return;
    }
    use simtwin::task::gpu::{O_DONE, O_FINAL_OBS, O_OBS, O_REWARD, O_WORDS};
    let c = cfg();
    let envs = 6;
    let mut host = CabinetEnv::new(&c.model, &c.task, BackendKind::Gpu, AdapterKind::Software, envs, 4).unwrap();
    let mut resident = CabinetEnv::new(&c.model, &c.task, BackendKind::Gpu, AdapterKind::Software, envs, 4).unwrap();
    host.reset_all().unwrap();
    resident.reset_all().unwrap();
    let k = host.action_dim();
    let ctx = resident.engine.as_gpu().unwrap().ctx.clone();
    // Offsets inside larger buffers, as a learner's allocator hands them out.
    let (action_offset, output_offset) = (256u64, 512u64);
    let actions_buf = ctx.storage("learner actions", &vec![0.0; 64 + envs * k]);
    let outputs_buf = ctx.storage("learner outputs", &vec![0.0; 128 + envs * O_WORDS]);
    let steps = c.task.episode_steps + 3;
    let mut worst = 0.0f32;
    for t in 0..steps {
        let actions: Vec<f32> = (0..envs * k).map(|i| (0.37 * (i + 5 * t) as f32).sin()).collect();
        let want = host.step(&actions).unwrap();
        ctx.write(&actions_buf, action_offset, bytemuck::cast_slice(&actions));
        let before = resident.traffic().unwrap();
        resident.step_resident((&actions_buf, action_offset), (&outputs_buf, output_offset)).unwrap();
        let moved = resident.traffic().unwrap().since(&before);
        assert_eq!((moved.uploads, moved.read_backs, moved.submissions), (0, 0, 1), "step {t}: {moved:?}");
        let words = ctx.read(&outputs_buf).unwrap();
        let w = |word: usize, e: usize| words[(output_offset / 4) as usize + word * envs + e];
        for e in 0..envs {
            assert_eq!(w(O_DONE, e) != 0.0, want.done[e], "step {t} environment {e}: done");
            worst = worst.max((w(O_REWARD, e) - want.reward[e]).abs());
            for i in 0..simtwin::task::OBS_DIM {
                worst = worst.max((w(O_OBS + i, e) - want.obs[e][i]).abs());
                if want.done[e] {
                    worst = worst.max((w(O_FINAL_OBS + i, e) - want.final_obs[e][i]).abs());
                }
            }
        }
    }
    assert_eq!(worst, 0.0, "the resident step differs from the host step by {worst}");
    // The host's episode bookkeeping catches up from the device.
    resident.sync_bookkeeping().unwrap();
    assert_eq!(resident.episode, host.episode);
    assert_eq!(resident.step_in_episode, host.step_in_episode);
    // A buffer too small for the step is refused with the sizes, before anything runs.
    let small = ctx.storage("small", &vec![0.0; envs]);
    let err = resident.step_resident((&small, 0), (&outputs_buf, 0)).unwrap_err().to_string();
    assert!(err.contains("actions buffer") && err.contains("needs"), "{err}");
}
