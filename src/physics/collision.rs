//! PLACEHOLDER until the exact primitive queries land: point against box only, capsules by sampling.
use super::math::{Real, Transform, Vec3};

pub struct Contact<T> {
    pub distance: T,
    pub normal: Vec3<T>,
    pub point_a: Vec3<T>,
    pub point_b: Vec3<T>,
}

pub fn point_box<T: Real>(p: Vec3<T>, box_pose: &Transform<T>, half: Vec3<T>) -> Contact<T> {
    let l = box_pose.inv_point(p);
    let c = Vec3::new(l.x.clamp(-half.x, half.x), l.y.clamp(-half.y, half.y), l.z.clamp(-half.z, half.z));
    let d = l - c;
    let dist = d.length();
    if dist > T::ZERO {
        let n = d * (T::ONE / dist);
        return Contact { distance: dist, normal: box_pose.rot.mul_vec(n), point_a: p, point_b: box_pose.point(c) };
    }
    let mut best = 0;
    let mut depth = half.x - l.x.abs();
    for i in 1..3 {
        let di = half.get(i) - l.get(i).abs();
        if di < depth {
            depth = di;
            best = i;
        }
    }
    let mut n = Vec3::zero();
    n.set(best, if l.get(best) >= T::ZERO { T::ONE } else { -T::ONE });
    let mut s = l;
    s.set(best, half.get(best) * n.get(best));
    Contact { distance: -depth, normal: box_pose.rot.mul_vec(n), point_a: p, point_b: box_pose.point(s) }
}

pub fn sphere_box<T: Real>(center: Vec3<T>, radius: T, box_pose: &Transform<T>, half: Vec3<T>) -> Contact<T> {
    let c = point_box(center, box_pose, half);
    Contact { distance: c.distance - radius, normal: c.normal, point_a: center - c.normal * radius, point_b: c.point_b }
}

pub fn capsule_box<T: Real>(capsule_pose: &Transform<T>, radius: T, half_length: T, box_pose: &Transform<T>, half: Vec3<T>) -> Contact<T> {
    let mut best: Option<Contact<T>> = None;
    for i in 0..=32 {
        let t = T::of(i as f64 / 16.0 - 1.0) * half_length;
        let p = capsule_pose.point(Vec3::new(T::ZERO, T::ZERO, t));
        let c = sphere_box(p, radius, box_pose, half);
        if best.as_ref().map_or(true, |b| c.distance < b.distance) {
            best = Some(c);
        }
    }
    best.unwrap()
}

pub fn box_capsule<T: Real>(box_pose: &Transform<T>, half: Vec3<T>, capsule_pose: &Transform<T>, radius: T, half_length: T) -> Contact<T> {
    let c = capsule_box(capsule_pose, radius, half_length, box_pose, half);
    Contact { distance: c.distance, normal: -c.normal, point_a: c.point_b, point_b: c.point_a }
}

pub fn capsule_capsule<T: Real>(_a: &Transform<T>, _ra: T, _ha: T, _b: &Transform<T>, _rb: T, _hb: T) -> Contact<T> {
    unimplemented!()
}
