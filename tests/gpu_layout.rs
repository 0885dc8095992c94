//! The WGSL records are generated from one Rust description, which this test holds to the Rust structs'
//! real offsets; then a kernel gathers and scatters every word on the GPU (lavapipe where no GPU exists).

mod common;
use common::software;
use simtwin::backend::layout::{wgsl_record, Field, Soa, PARAMS_FIELDS, STATE_FIELDS};
use simtwin::physics::{Params, State};
use std::mem::{offset_of, size_of};

fn offsets(fields: &[Field]) -> Vec<(&'static str, usize)> {
    let mut out = Vec::new();
    let mut w = 0;
    for f in fields {
        out.push((f.name, w * 4));
        w += f.words();
    }
    out
}

macro_rules! check_offsets {
    ($ty:ty, $fields:expr, $($f:ident),*) => {{
        let o = offsets($fields);
        let names: Vec<&str> = o.iter().map(|x| x.0).collect();
        assert_eq!(names, vec![$(stringify!($f)),*], "field list out of order or incomplete");
        $( assert_eq!(o.iter().find(|x| x.0 == stringify!($f)).unwrap().1, offset_of!($ty, $f), "offset of {}", stringify!($f)); )*
        assert_eq!($fields.iter().map(Field::words).sum::<usize>() * 4, size_of::<$ty>());
    }};
}

#[test]
fn wgsl_layout_matches_the_rust_structs() {
    check_offsets!(
        State<f32>,
        STATE_FIELDS,
        q,
        qd,
        qd_filtered,
        integral,
        q_target,
        ext_force,
        applied,
        spring,
        history,
        head,
        contact_wrench,
        estimated_wrench,
        tau_actuator,
        contact_force
    );
    check_offsets!(
        Params<f32>,
        PARAMS_FIELDS,
        kp,
        kd,
        damping,
        friction,
        q_offset,
        mass_scale,
        inertia_scale,
        gravity_comp,
        payload_mass,
        payload_com,
        delay,
        velocity_filter,
        integral_rate,
        robot_base,
        cabinet_base,
        handle_radius,
        handle_half_length,
        contact
    );
}

#[test]
fn records_round_trip_through_the_gpu() {
    let Some(ctx) = software() else { return };
    let envs = 70u32;
    // Every word distinct, so a misplaced word is seen.
    let words_per = Soa::<State<f32>>::WORDS;
    let state: Vec<f32> = (0..words_per * envs as usize).map(|i| i as f32 * 0.5).collect();
    let pwords = Soa::<Params<f32>>::WORDS;
    let params: Vec<f32> = (0..pwords * envs as usize).map(|i| -(i as f32)).collect();
    let src = format!(
        "@group(0) @binding(0) var<storage, read_write> state_buf: array<f32>;\n\
         @group(0) @binding(1) var<storage, read_write> params_buf: array<f32>;\n\
         @group(0) @binding(2) var<storage, read_write> out_buf: array<f32>;\n\
         fn n_envs() -> u32 {{ return {envs}u; }}\n{}\n{}\n\
         @compute @workgroup_size(64) fn main(@builtin(global_invocation_id) id: vec3<u32>) {{\n\
           let e = id.x; if (e >= n_envs()) {{ return; }}\n\
           var s = load_state(e); let p = load_params(e);\n\
           s.q[3] = s.q[3] + 1.0; s.head = p.contact.friction;\n\
           store_state(e, &s);\n\
           out_buf[e] = p.contact.friction + p.kp[1];\n}}\n",
        wgsl_record("State", STATE_FIELDS, "state_buf", true),
        wgsl_record("Params", PARAMS_FIELDS, "params_buf", false)
    );
    let out = ctx.run_kernel("layout", &src, "main", &[&state, &params, &vec![0.0; envs as usize]], envs).unwrap();
    let n = envs as usize;
    let friction_word = offset_of!(Params<f32>, contact) / 4 + 4;
    let head_word = offset_of!(State<f32>, head) / 4;
    for e in 0..n {
        for w in 0..words_per {
            let expected = if w == 3 {
                state[w * n + e] + 1.0
            } else if w == head_word {
                params[friction_word * n + e]
            } else {
                state[w * n + e]
            };
            assert_eq!(out[0][w * n + e], expected, "env {e} word {w}");
        }
        assert_eq!(out[2][e], params[friction_word * n + e] + params[(offset_of!(Params<f32>, kp) / 4 + 1) * n + e]);
    }
}
