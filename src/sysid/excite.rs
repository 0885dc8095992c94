//! An identification trajectory for the arm: per joint, a band-limited multi-sine around a centre pose
//! (a few sines at distinct frequencies, random phases from the seed, so that every joint moves at
//! every frequency of the band in its own way), faded in and out between rests. It stays within the
//! joints' limits and a speed limit, and keeps the hand a clearance away from the drawer's front, so
//! that it can be played on the robot beside the cabinet. Every effect of the library shows in such a
//! sweep except the cabinet and drawer ones: delays and damping in the fast parts, friction at each
//! reversal, loads and gravity over the configurations visited, offsets at the rests.

use crate::backend::random::{Draws, Stream};
use crate::physics::{ModelConfig, State};
use crate::task::observation::{features, TaskFrames};

/// `simtwin excite` settings.
#[derive(Clone, Debug)]
pub struct ExciteConfig {
    pub seed: u64,
    /// Rest before and after the sweep, the fade in and out, and the sweep between (s).
    pub rest: f64,
    pub fade: f64,
    pub sweep: f64,
    /// Command rate (Hz).
    pub rate: f64,
    /// The band of the multi-sines (Hz).
    pub band: (f64, f64),
    /// Sines per joint.
    pub sines: usize,
    /// Peak excursion per arm joint (rad) before the limits and the clearance scale it down.
    pub amplitude: Vec<f64>,
    /// The fastest any joint may be commanded to move (rad/s).
    pub max_speed: f64,
    /// Distance (m) the finger and grasp points keep from the drawer's front plane, on the robot's side.
    pub clearance: f64,
}

impl Default for ExciteConfig {
    fn default() -> ExciteConfig {
        ExciteConfig {
            seed: 1,
            rest: 2.0,
            fade: 1.0,
            sweep: 8.0,
            rate: 100.0,
            band: (0.15, 1.0),
            sines: 4,
            amplitude: vec![0.25, 0.2, 0.3, 0.3, 0.4, 0.3, 0.5],
            max_speed: 0.6,
            clearance: 0.1,
        }
    }
}

/// The trajectory: arm position commands at `rate`, arm joints in the model's order.
pub struct Excitation {
    pub commands: Vec<Vec<f64>>,
    pub rate: f64,
    /// The smallest distance the hand kept from the drawer's front plane (m).
    pub clearance: f64,
}

/// The sweep around the model's reset pose. Fails where the pose itself is too close to the cabinet.
pub fn excitation(model: &ModelConfig, ex: &ExciteConfig) -> anyhow::Result<Excitation> {
    let (scene, p) = model.build()?;
    let arm = &scene.arm_dofs;
    anyhow::ensure!(ex.amplitude.len() == arm.len(), "excite: {} amplitudes for {} arm joints", ex.amplitude.len(), arm.len());
    anyhow::ensure!(
        ex.rate > 0.0 && ex.sweep > 2.0 * ex.fade && ex.rest >= 0.0,
        "excite: the sweep must be longer than its fades"
    );
    let frames = TaskFrames::new(&scene)?;
    // The hand's distance from the drawer's front plane, on the robot's side (positive there).
    let plane = |q: &[f32]| -> f32 {
        let f = features(&scene, &frames, &p, &State::at_rest(q));
        [f.left_point, f.right_point, f.grasp_point]
            .iter()
            .map(|pt| (*pt - f.handle_point).dot(f.drawer_x))
            .fold(f32::INFINITY, f32::min)
    };
    let reset = scene.reset_configuration();
    let side = plane(&reset).signum();
    let centre = back_off(&scene, &reset, |q| side * plane(q), 2.0 * ex.clearance);
    let n = ((2.0 * ex.rest + ex.sweep) * ex.rate).round() as usize + 1;
    let freqs: Vec<f64> =
        (0..ex.sines.max(1) + 2).map(|k| ex.band.0 + (ex.band.1 - ex.band.0) * k as f64 / (ex.sines.max(1) + 1) as f64).collect();
    // Its own counter block: the diagnosis's ensemble draws from environment indices 0, 1, ...
    let mut draw = Draws::new(ex.seed, u32::MAX, 0, Stream::Diagnose);
    // Per joint: a unit-peak multi-sine over the sweep, times the fade envelope.
    let mut shape = vec![vec![0.0; arm.len()]; n];
    for j in 0..arm.len() {
        // Each joint takes `sines` of the band's frequencies, in its own order.
        let mut f = freqs.clone();
        for i in (1..f.len()).rev() {
            let k = ((draw.uniform() as f64) * (i + 1) as f64) as usize;
            f.swap(i, k.min(i));
        }
        let phases: Vec<f64> = (0..ex.sines.max(1)).map(|_| std::f64::consts::TAU * draw.uniform() as f64).collect();
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let ts = i as f64 / ex.rate - ex.rest;
                f.iter().zip(&phases).map(|(fk, ph)| (std::f64::consts::TAU * fk * ts + ph).sin()).sum::<f64>()
            })
            .collect();
        let in_sweep = |i: usize| {
            let ts = i as f64 / ex.rate - ex.rest;
            (0.0..=ex.sweep).contains(&ts)
        };
        let peak = (0..n).filter(|i| in_sweep(*i)).map(|i| x[i].abs()).fold(0.0, f64::max).max(1e-9);
        for i in 0..n {
            let ts = i as f64 / ex.rate - ex.rest;
            let e = (ts.min(ex.sweep - ts) / ex.fade).clamp(0.0, 1.0);
            shape[i][j] = (0.5 - 0.5 * (std::f64::consts::PI * e).cos()) * x[i] / peak;
        }
    }
    // Per joint, the largest amplitude within the limits and the speed limit.
    let amp: Vec<f64> = (0..arm.len())
        .map(|j| {
            let dof = &scene.tree.dofs[arm[j]];
            let c = centre[arm[j]] as f64;
            let room = (dof.upper as f64 - c).min(c - dof.lower as f64) * 0.95;
            let speed = shape.windows(2).map(|w| (w[1][j] - w[0][j]).abs() * ex.rate).fold(0.0, f64::max).max(1e-9);
            ex.amplitude[j].min(room.max(0.0)).min(ex.max_speed / speed)
        })
        .collect();
    let at = |scale: f64, i: usize| -> f32 {
        let mut q = centre.clone();
        for (j, &d) in arm.iter().enumerate() {
            q[d] = centre[d] + (scale * amp[j] * shape[i][j]) as f32;
        }
        plane(&q)
    };
    let clear = |scale: f64| (0..n).step_by(5).map(|i| side * at(scale, i)).fold(f32::INFINITY, f32::min) as f64;
    anyhow::ensure!(
        clear(0.0) >= ex.clearance,
        "excite: the centre pose is {:.3} m from the drawer's front, less than the clearance {} m",
        clear(0.0),
        ex.clearance
    );
    let mut scale = 1.0;
    while clear(scale) < ex.clearance {
        scale *= 0.8;
    }
    let commands =
        (0..n).map(|i| arm.iter().enumerate().map(|(j, &d)| centre[d] as f64 + scale * amp[j] * shape[i][j]).collect()).collect();
    Ok(Excitation { commands, rate: ex.rate, clearance: clear(scale) })
}

/// The reset pose moved back from the cabinet: steps of the shoulder, elbow and wrist pitch (s1, e1,
/// w1, the joints that fold the arm in the vertical plane), each the one that gains most distance,
/// until `distance` reaches `want` or no step gains any. The reset pose itself grasps from a few
/// centimetres in front of the bar.
fn back_off(scene: &crate::physics::Scene<f32>, reset: &[f32], distance: impl Fn(&[f32]) -> f32, want: f64) -> Vec<f32> {
    const STEP: f32 = 0.05;
    let folding: Vec<usize> = [1usize, 3, 5].iter().filter_map(|&k| scene.arm_dofs.get(k).copied()).collect();
    let mut q = reset.to_vec();
    for _ in 0..60 {
        let now = distance(&q);
        if now as f64 >= want {
            break;
        }
        let mut best: Option<(f32, Vec<f32>)> = None;
        for &d in &folding {
            for dir in [-1.0f32, 1.0] {
                let dof = &scene.tree.dofs[d];
                let mut t = q.clone();
                t[d] = (q[d] + dir * STEP).clamp(dof.lower + 0.2, dof.upper - 0.2);
                let gain = distance(&t) - now;
                if gain > 0.0 && best.as_ref().is_none_or(|b| gain > b.0) {
                    best = Some((gain, t));
                }
            }
        }
        match best {
            Some((_, t)) => q = t,
            None => break,
        }
    }
    q
}

/// The commands as CSV: `t` and `cmd.<joint>` per arm joint, one row per command (the format
/// `simtwin excite --play` and `diagnose`'s CSV input read).
pub fn to_csv(ex: &Excitation, joints: &[String]) -> String {
    let mut s = String::from("t");
    for j in joints {
        s += &format!(",cmd.{j}");
    }
    s.push('\n');
    for (i, c) in ex.commands.iter().enumerate() {
        s += &format!("{:.4}", i as f64 / ex.rate);
        for x in c {
            s += &format!(",{x:.6}");
        }
        s.push('\n');
    }
    s
}
