//! Structure-of-arrays storage for per-environment records: word `k` of environment `e` lives at
//! `[k * envs + e]`, so that neighbouring GPU threads (environments) read neighbouring words. Any
//! `#[repr(C)]` record made only of `f32` can be stored; the CPU backend gathers one environment's
//! record, steps it and scatters it back.

use bytemuck::Pod;
use std::marker::PhantomData;

pub struct Soa<R: Pod> {
    envs: usize,
    words: Vec<f32>,
    _record: PhantomData<R>,
}

impl<R: Pod> Soa<R> {
    pub const WORDS: usize = std::mem::size_of::<R>() / 4;

    pub fn new(envs: usize, init: &R) -> Soa<R> {
        assert_eq!(std::mem::size_of::<R>() % 4, 0, "records are made of 32-bit words");
        let mut s = Soa { envs, words: vec![0.0; Self::WORDS * envs], _record: PhantomData };
        for e in 0..envs {
            s.set(e, init);
        }
        s
    }

    pub fn envs(&self) -> usize {
        self.envs
    }

    /// Wraps words laid out as `[word][env]` (a buffer read back from the GPU).
    pub fn from_words(envs: usize, words: Vec<f32>) -> Soa<R> {
        assert_eq!(words.len(), Self::WORDS * envs, "a {}-word record for {envs} environments", Self::WORDS);
        Soa { envs, words, _record: PhantomData }
    }

    pub fn get(&self, e: usize) -> R {
        let mut r = R::zeroed();
        let dst: &mut [f32] = bytemuck::cast_slice_mut(std::slice::from_mut(&mut r));
        for (k, w) in dst.iter_mut().enumerate() {
            *w = self.words[k * self.envs + e];
        }
        r
    }

    pub fn set(&mut self, e: usize, r: &R) {
        let src: &[f32] = bytemuck::cast_slice(std::slice::from_ref(r));
        for (k, w) in src.iter().enumerate() {
            self.words[k * self.envs + e] = *w;
        }
    }

    /// The raw words, `[word][env]`, as a GPU buffer holds them.
    pub fn words(&self) -> &[f32] {
        &self.words
    }

    pub fn words_mut(&mut self) -> &mut [f32] {
        &mut self.words
    }

    /// A handle for writing distinct environments from several threads at once.
    pub fn shared(&mut self) -> SharedSoa<'_, R> {
        SharedSoa { envs: self.envs, ptr: self.words.as_mut_ptr(), _borrow: PhantomData }
    }
}

/// Parallel access to a [`Soa`]: each environment is read and written by one thread only.
pub struct SharedSoa<'a, R> {
    envs: usize,
    ptr: *mut f32,
    _borrow: PhantomData<&'a mut R>,
}

// SAFETY: `get` and `set` touch only the words of environment `e`; callers give each environment to one
// thread (the CPU backend hands out each env index once per parallel iteration).
unsafe impl<R> Sync for SharedSoa<'_, R> {}
unsafe impl<R> Send for SharedSoa<'_, R> {}

impl<R: Pod> SharedSoa<'_, R> {
    /// # Safety
    /// No other thread may write environment `e` during the call.
    pub unsafe fn get(&self, e: usize) -> R {
        assert!(e < self.envs);
        let mut r = R::zeroed();
        let dst: &mut [f32] = bytemuck::cast_slice_mut(std::slice::from_mut(&mut r));
        for (k, w) in dst.iter_mut().enumerate() {
            *w = *self.ptr.add(k * self.envs + e);
        }
        r
    }

    /// # Safety
    /// No other thread may read or write environment `e` during the call.
    pub unsafe fn set(&self, e: usize, r: &R) {
        assert!(e < self.envs);
        let src: &[f32] = bytemuck::cast_slice(std::slice::from_ref(r));
        for (k, w) in src.iter().enumerate() {
            *self.ptr.add(k * self.envs + e) = *w;
        }
    }
}

/// One field of a flat `f32` record, for generating its WGSL twin: a scalar, an array (`dims`, outer
/// first) or a nested record.
pub struct Field {
    pub name: &'static str,
    pub kind: FieldKind,
}

pub enum FieldKind {
    Scalar,
    Array(&'static [usize]),
    Record(&'static str, &'static [Field]),
}

impl Field {
    pub fn words(&self) -> usize {
        match &self.kind {
            FieldKind::Scalar => 1,
            FieldKind::Array(d) => d.iter().product(),
            FieldKind::Record(_, f) => f.iter().map(Field::words).sum(),
        }
    }
}

use crate::physics::scene::MAX_CONTACTS;
use crate::physics::state::MAX_DELAY;
use crate::physics::tree::{MAX_BODIES, MAX_DOFS};

const fn scalar(name: &'static str) -> Field {
    Field { name, kind: FieldKind::Scalar }
}
const fn array(name: &'static str, dims: &'static [usize]) -> Field {
    Field { name, kind: FieldKind::Array(dims) }
}

/// `physics::State<f32>`, field for field (a test holds it to the Rust offsets).
pub const STATE_FIELDS: &[Field] = &[
    array("q", &[MAX_DOFS]),
    array("qd", &[MAX_DOFS]),
    array("qd_filtered", &[MAX_DOFS]),
    array("integral", &[MAX_DOFS]),
    array("q_target", &[MAX_DOFS]),
    array("ext_force", &[3]),
    array("applied", &[MAX_DOFS]),
    array("spring", &[MAX_CONTACTS, 3]),
    array("history", &[MAX_DELAY, MAX_DOFS]),
    scalar("head"),
    array("contact_wrench", &[6]),
    array("estimated_wrench", &[6]),
    array("tau_actuator", &[MAX_DOFS]),
    array("contact_force", &[MAX_CONTACTS]),
];

pub const CONTACT_FIELDS: &[Field] =
    &[scalar("stiffness"), scalar("damping"), scalar("tangential_stiffness"), scalar("tangential_damping"), scalar("friction")];

/// `physics::Params<f32>`, field for field.
pub const PARAMS_FIELDS: &[Field] = &[
    array("kp", &[MAX_DOFS]),
    array("kd", &[MAX_DOFS]),
    array("damping", &[MAX_DOFS]),
    array("friction", &[MAX_DOFS]),
    array("q_offset", &[MAX_DOFS]),
    array("mass_scale", &[MAX_BODIES]),
    array("inertia_scale", &[MAX_BODIES]),
    scalar("gravity_comp"),
    scalar("payload_mass"),
    array("payload_com", &[3]),
    scalar("delay"),
    scalar("velocity_filter"),
    scalar("integral_rate"),
    array("robot_base", &[4]),
    array("cabinet_base", &[4]),
    scalar("handle_radius"),
    scalar("handle_half_length"),
    Field { name: "contact", kind: FieldKind::Record("ContactParams", CONTACT_FIELDS) },
];

fn wgsl_type(f: &Field) -> String {
    match &f.kind {
        FieldKind::Scalar => "f32".into(),
        FieldKind::Array(dims) => dims.iter().rev().fold("f32".to_string(), |inner, d| format!("array<{inner}, {d}>")),
        FieldKind::Record(name, _) => name.to_string(),
    }
}

/// WGSL declaration of a record and the functions that gather it from and scatter it to a
/// structure-of-arrays buffer (`buf[word * n_envs + env]`), in the same word order as Rust.
pub fn wgsl_record(name: &str, fields: &'static [Field], buffer: &str, writable: bool) -> String {
    let mut out = String::new();
    let mut nested = Vec::new();
    collect_records(fields, &mut nested);
    for (rname, rfields) in nested {
        out += &format!("struct {rname} {{\n");
        for f in rfields {
            out += &format!("    {}: {},\n", f.name, wgsl_type(f));
        }
        out += "}\n";
    }
    out += &format!("struct {name} {{\n");
    for f in fields {
        out += &format!("    {}: {},\n", f.name, wgsl_type(f));
    }
    out += "}\n";
    let lname = name.to_lowercase();
    let mut load = format!("fn load_{lname}(env: u32) -> {name} {{\n    var r: {name};\n    let n = n_envs();\n");
    let mut store = format!("fn store_{lname}(env: u32, r: ptr<function, {name}>) {{\n    let n = n_envs();\n");
    let mut word = 0usize;
    emit_access(fields, "r", &mut word, buffer, &mut load, &mut store);
    load += "    return r;\n}\n";
    store += "}\n";
    out += &load;
    if writable {
        out += &store;
    }
    out
}

fn collect_records(fields: &'static [Field], out: &mut Vec<(&'static str, &'static [Field])>) {
    for f in fields {
        if let FieldKind::Record(n, sub) = &f.kind {
            collect_records(sub, out);
            if !out.iter().any(|(m, _)| m == n) {
                out.push((n, sub));
            }
        }
    }
}

fn emit_access(fields: &[Field], path: &str, word: &mut usize, buffer: &str, load: &mut String, store: &mut String) {
    for f in fields {
        let p = format!("{path}.{}", f.name);
        match &f.kind {
            FieldKind::Scalar => {
                *load += &format!("    {p} = {buffer}[{}u * n + env];\n", *word);
                *store += &format!("    {buffer}[{}u * n + env] = (*r){};\n", *word, &p[1..]);
                *word += 1;
            }
            FieldKind::Array(dims) => {
                let words: usize = dims.iter().product();
                let (idx, sub) = match dims.len() {
                    1 => ("i".to_string(), "[i]".to_string()),
                    2 => (format!("i * {}u + j", dims[1]), "[i][j]".to_string()),
                    _ => unreachable!("records hold arrays of rank 1 or 2"),
                };
                let (open, close) = match dims.len() {
                    1 => (format!("    for (var i = 0u; i < {}u; i++) {{\n", dims[0]), "    }\n".to_string()),
                    _ => (
                        format!("    for (var i = 0u; i < {}u; i++) {{ for (var j = 0u; j < {}u; j++) {{\n", dims[0], dims[1]),
                        "    } }\n".to_string(),
                    ),
                };
                *load += &format!("{open}        {p}{sub} = {buffer}[({}u + {idx}) * n + env];\n{close}", *word);
                *store += &format!("{open}        {buffer}[({}u + {idx}) * n + env] = (*r){}{sub};\n{close}", *word, &p[1..]);
                *word += words;
            }
            FieldKind::Record(_, sub) => emit_access(sub, &p, word, buffer, load, store),
        }
    }
}
