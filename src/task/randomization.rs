//! Domain randomisation as the paper's Table I, drawn per environment at every reset from the shared
//! counter-based generator keyed by (seed, environment, episode), so both backends draw the same.

use super::config::{Noise, Randomization};
use crate::backend::random::{Draws, Stream};
use crate::physics::scene::{Scene, ROBOT};
use crate::physics::Params;

/// Scaling factors are kept at least this large, so a 5-sigma draw cannot make a mass negative.
const MIN_SCALE: f32 = 0.05;

fn additive(d: &mut Draws, n: &Noise) -> f32 {
    n.mean as f32 + n.std as f32 * d.normal()
}

fn scaling(d: &mut Draws, n: &Noise) -> f32 {
    (1.0 + additive(d, n)).max(MIN_SCALE)
}

/// The parameters of one episode of one environment. Every entry draws its numbers whether enabled or
/// not, so that switching one entry off leaves the others' draws unchanged.
pub fn randomize(scene: &Scene<f32>, nominal: &Params<f32>, r: &Randomization, seed: u64, env: u32, episode: u32) -> Params<f32> {
    let mut p = *nominal;
    if !r.enabled {
        return p;
    }
    let mut d = Draws::new(seed, env, episode, Stream::Reset);
    for axis in 0..3 {
        p.cabinet_base[axis] += additive(&mut d, &r.cabinet_position[axis]);
    }
    for (b, body) in scene.tree.bodies.iter().enumerate() {
        let s = scaling(&mut d, &r.baxter_inertia);
        if body.articulation == ROBOT && body.parent.is_some() {
            p.inertia_scale[b] = nominal.inertia_scale[b] * s;
        }
    }
    let baxter_friction = scaling(&mut d, &r.baxter_friction);
    for &dof in &scene.robot_dofs {
        p.damping[dof] = nominal.damping[dof] * baxter_friction;
        p.friction[dof] = nominal.friction[dof] * baxter_friction;
    }
    let cabinet_friction = scaling(&mut d, &r.cabinet_friction);
    let drawer = scene.drawer_dof;
    p.damping[drawer] = nominal.damping[drawer] * cabinet_friction;
    p.friction[drawer] = nominal.friction[drawer] * cabinet_friction;
    p.contact.friction = nominal.contact.friction * cabinet_friction;
    let mass = scaling(&mut d, &r.cabinet_mass);
    let drawer_body = scene.tree.dofs[drawer].body;
    p.mass_scale[drawer_body] = nominal.mass_scale[drawer_body] * mass;
    p
}

/// Additive action noise of one control step (`Stream::Action`), one value per action component.
pub fn action_noise(r: &Randomization, seed: u64, env: u32, episode: u32, step: u32, out: &mut [f32]) {
    if !r.enabled || r.actions.std == 0.0 && r.actions.mean == 0.0 {
        out.iter_mut().for_each(|v| *v = 0.0);
        return;
    }
    // Twelve uniforms per normal, at most 16 components: 48 blocks of four per step.
    let mut d = Draws::new(seed, env, episode, Stream::Action).starting_at(step * 48);
    for v in out.iter_mut() {
        *v = additive(&mut d, &r.actions);
    }
}

/// Sensor noise of one observation (`Stream::Observation`), N(0, std) per component.
pub fn observation_noise(std: f64, seed: u64, env: u32, episode: u32, step: u32, out: &mut [f32]) {
    if std == 0.0 {
        return;
    }
    let mut d = Draws::new(seed, env, episode, Stream::Observation).starting_at(step * 48);
    for v in out.iter_mut() {
        *v += std as f32 * d.normal();
    }
}
