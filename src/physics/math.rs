//! Small dense math generic over the scalar: `f32` is what the simulator and the WGSL shaders use,
//! `f64` is for independent checks (`simtwin dynamics`, tests that bound the f32 error).

use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

pub trait Real:
    Copy
    + Default
    + PartialOrd
    + Send
    + Sync
    + std::fmt::Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + 'static
{
    const ZERO: Self;
    const ONE: Self;
    fn of(v: f64) -> Self;
    fn to_f64(self) -> f64;
    fn sqrt(self) -> Self;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
    fn abs(self) -> Self;
    fn max(self, o: Self) -> Self;
    fn min(self, o: Self) -> Self;
    fn is_finite(self) -> bool;
    fn clamp(self, lo: Self, hi: Self) -> Self {
        self.max(lo).min(hi)
    }
}

macro_rules! impl_real {
    ($t:ty) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            #[inline(always)]
            fn of(v: f64) -> Self {
                v as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn sin(self) -> Self {
                <$t>::sin(self)
            }
            #[inline(always)]
            fn cos(self) -> Self {
                <$t>::cos(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline(always)]
            fn max(self, o: Self) -> Self {
                <$t>::max(self, o)
            }
            #[inline(always)]
            fn min(self, o: Self) -> Self {
                <$t>::min(self, o)
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
        }
    };
}
impl_real!(f32);
impl_real!(f64);

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vec3<T> {
    pub x: T,
    pub y: T,
    pub z: T,
}

#[inline(always)]
pub fn vec3<T>(x: T, y: T, z: T) -> Vec3<T> {
    Vec3 { x, y, z }
}

impl<T: Real> Vec3<T> {
    pub const fn new(x: T, y: T, z: T) -> Self {
        Vec3 { x, y, z }
    }
    pub fn zero() -> Self {
        Vec3 { x: T::ZERO, y: T::ZERO, z: T::ZERO }
    }
    pub fn from_f64(v: glam::DVec3) -> Self {
        Vec3 { x: T::of(v.x), y: T::of(v.y), z: T::of(v.z) }
    }
    pub fn to_f64(self) -> glam::DVec3 {
        glam::DVec3::new(self.x.to_f64(), self.y.to_f64(), self.z.to_f64())
    }
    pub fn to_array(self) -> [T; 3] {
        [self.x, self.y, self.z]
    }
    pub fn from_array(a: [T; 3]) -> Self {
        Vec3 { x: a[0], y: a[1], z: a[2] }
    }
    #[inline(always)]
    pub fn dot(self, o: Self) -> T {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    #[inline(always)]
    pub fn cross(self, o: Self) -> Self {
        Vec3 { x: self.y * o.z - self.z * o.y, y: self.z * o.x - self.x * o.z, z: self.x * o.y - self.y * o.x }
    }
    #[inline(always)]
    pub fn length_squared(self) -> T {
        self.dot(self)
    }
    #[inline(always)]
    pub fn length(self) -> T {
        self.dot(self).sqrt()
    }
    /// The unit vector, or zero for a zero vector (callers pick a fallback direction).
    pub fn normalize_or_zero(self) -> Self {
        let l = self.length();
        if l > T::ZERO {
            self * (T::ONE / l)
        } else {
            Self::zero()
        }
    }
    pub fn get(self, i: usize) -> T {
        match i {
            0 => self.x,
            1 => self.y,
            _ => self.z,
        }
    }
    pub fn set(&mut self, i: usize, v: T) {
        match i {
            0 => self.x = v,
            1 => self.y = v,
            _ => self.z = v,
        }
    }
    pub fn abs(self) -> Self {
        Vec3 { x: self.x.abs(), y: self.y.abs(), z: self.z.abs() }
    }
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
}

impl<T: Real> Add for Vec3<T> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Vec3 { x: self.x + o.x, y: self.y + o.y, z: self.z + o.z }
    }
}
impl<T: Real> Sub for Vec3<T> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Vec3 { x: self.x - o.x, y: self.y - o.y, z: self.z - o.z }
    }
}
impl<T: Real> Neg for Vec3<T> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Vec3 { x: -self.x, y: -self.y, z: -self.z }
    }
}
impl<T: Real> Mul<T> for Vec3<T> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, s: T) -> Self {
        Vec3 { x: self.x * s, y: self.y * s, z: self.z * s }
    }
}
impl<T: Real> AddAssign for Vec3<T> {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}
impl<T: Real> SubAssign for Vec3<T> {
    #[inline(always)]
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}

/// A 3x3 matrix stored by rows.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Mat3<T> {
    pub rows: [Vec3<T>; 3],
}

impl<T: Real> Mat3<T> {
    pub fn identity() -> Self {
        let (o, z) = (T::ONE, T::ZERO);
        Mat3 { rows: [vec3(o, z, z), vec3(z, o, z), vec3(z, z, o)] }
    }
    pub fn zero() -> Self {
        Mat3 { rows: [Vec3::zero(); 3] }
    }
    pub fn from_f64(m: glam::DMat3) -> Self {
        let r = m.transpose();
        Mat3 { rows: [Vec3::from_f64(r.x_axis), Vec3::from_f64(r.y_axis), Vec3::from_f64(r.z_axis)] }
    }
    pub fn to_f64(&self) -> glam::DMat3 {
        glam::DMat3::from_cols(self.rows[0].to_f64(), self.rows[1].to_f64(), self.rows[2].to_f64()).transpose()
    }
    pub fn col(&self, j: usize) -> Vec3<T> {
        vec3(self.rows[0].get(j), self.rows[1].get(j), self.rows[2].get(j))
    }
    #[inline(always)]
    pub fn mul_vec(&self, v: Vec3<T>) -> Vec3<T> {
        vec3(self.rows[0].dot(v), self.rows[1].dot(v), self.rows[2].dot(v))
    }
    /// `self^T v`
    #[inline(always)]
    pub fn tmul_vec(&self, v: Vec3<T>) -> Vec3<T> {
        self.rows[0] * v.x + self.rows[1] * v.y + self.rows[2] * v.z
    }
    pub fn transpose(&self) -> Self {
        Mat3 { rows: [self.col(0), self.col(1), self.col(2)] }
    }
    pub fn mul_mat(&self, o: &Self) -> Self {
        let ot = o.transpose();
        let row = |r: Vec3<T>| vec3(r.dot(ot.rows[0]), r.dot(ot.rows[1]), r.dot(ot.rows[2]));
        Mat3 { rows: [row(self.rows[0]), row(self.rows[1]), row(self.rows[2])] }
    }
    pub fn scale(&self, s: T) -> Self {
        Mat3 { rows: [self.rows[0] * s, self.rows[1] * s, self.rows[2] * s] }
    }
    pub fn add(&self, o: &Self) -> Self {
        Mat3 { rows: [self.rows[0] + o.rows[0], self.rows[1] + o.rows[1], self.rows[2] + o.rows[2]] }
    }
    /// `R A R^T`: a tensor given in a body frame, expressed in the frame `R` maps into.
    pub fn rotate_tensor(r: &Self, a: &Self) -> Self {
        r.mul_mat(a).mul_mat(&r.transpose())
    }
    /// Rotation by `angle` about the unit `axis` (Rodrigues).
    pub fn from_axis_angle(axis: Vec3<T>, angle: T) -> Self {
        let (s, c) = (angle.sin(), angle.cos());
        let t = T::ONE - c;
        let (x, y, z) = (axis.x, axis.y, axis.z);
        Mat3 {
            rows: [
                vec3(t * x * x + c, t * x * y - s * z, t * x * z + s * y),
                vec3(t * x * y + s * z, t * y * y + c, t * y * z - s * x),
                vec3(t * x * z - s * y, t * y * z + s * x, t * z * z + c),
            ],
        }
    }
    /// Parallel-axis term `m (|d|^2 I - d d^T)`.
    pub fn parallel_axis(m: T, d: Vec3<T>) -> Self {
        let dd = d.dot(d);
        Mat3 {
            rows: [
                vec3(m * (dd - d.x * d.x), -m * d.x * d.y, -m * d.x * d.z),
                vec3(-m * d.y * d.x, m * (dd - d.y * d.y), -m * d.y * d.z),
                vec3(-m * d.z * d.x, -m * d.z * d.y, m * (dd - d.z * d.z)),
            ],
        }
    }
}

/// A rigid transform `p_parent = rot * p_child + pos`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Transform<T> {
    pub rot: Mat3<T>,
    pub pos: Vec3<T>,
}

impl<T: Real> Transform<T> {
    pub fn identity() -> Self {
        Transform { rot: Mat3::identity(), pos: Vec3::zero() }
    }
    pub fn from_pose(p: &crate::model::Pose) -> Self {
        Transform { rot: Mat3::from_f64(p.rotation), pos: Vec3::from_f64(p.translation) }
    }
    #[inline(always)]
    pub fn compose(&self, o: &Self) -> Self {
        Transform { rot: self.rot.mul_mat(&o.rot), pos: self.rot.mul_vec(o.pos) + self.pos }
    }
    #[inline(always)]
    pub fn point(&self, p: Vec3<T>) -> Vec3<T> {
        self.rot.mul_vec(p) + self.pos
    }
    /// The inverse map, world to local.
    #[inline(always)]
    pub fn inv_point(&self, p: Vec3<T>) -> Vec3<T> {
        self.rot.tmul_vec(p - self.pos)
    }
    pub fn inverse(&self) -> Self {
        let rt = self.rot.transpose();
        Transform { rot: rt, pos: -rt.mul_vec(self.pos) }
    }
    /// Unit quaternion (w, x, y, z) of the rotation (Shepperd's method).
    pub fn quat_wxyz(&self) -> [f64; 4] {
        let m = self.rot.to_f64();
        let q = glam::DQuat::from_mat3(&m).normalize();
        let q = if q.w < 0.0 { -q } else { q };
        [q.w, q.x, q.y, q.z]
    }
}

/// Cholesky factorisation in place of a symmetric positive-definite `n x n` matrix stored row-major in
/// `a` with row stride `s`; the lower triangle then holds L. Returns false if a pivot is not positive.
pub fn cholesky_in_place<T: Real>(a: &mut [T], n: usize, s: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * s + j];
        for k in 0..j {
            d -= a[j * s + k] * a[j * s + k];
        }
        if !(d > T::ZERO) {
            return false;
        }
        let d = d.sqrt();
        a[j * s + j] = d;
        let inv = T::ONE / d;
        for i in j + 1..n {
            let mut v = a[i * s + j];
            for k in 0..j {
                v -= a[i * s + k] * a[j * s + k];
            }
            a[i * s + j] = v * inv;
        }
    }
    true
}

/// Solves `L L^T x = b` in place with the factor from [`cholesky_in_place`].
pub fn cholesky_solve<T: Real>(l: &[T], n: usize, s: usize, b: &mut [T]) {
    for i in 0..n {
        let mut v = b[i];
        for k in 0..i {
            v -= l[i * s + k] * b[k];
        }
        b[i] = v / l[i * s + i];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for k in i + 1..n {
            v -= l[k * s + i] * b[k];
        }
        b[i] = v / l[i * s + i];
    }
}
