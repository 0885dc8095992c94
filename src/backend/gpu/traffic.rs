//! What crosses between the host and the GPU engine's device, counted where it crosses: every upload
//! (`queue.write_buffer`, a buffer created with contents), every read-back (a staging copy mapped on
//! the host, which waits for the device) and every queue submission. The GPU engine's own traffic
//! only: a learner on the same device (burn's wgpu backend) submits through its own runtime.

use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

/// The running counters of one device context.
#[derive(Debug, Default)]
pub struct Traffic {
    uploaded_bytes: AtomicU64,
    uploads: AtomicU64,
    read_back_bytes: AtomicU64,
    read_backs: AtomicU64,
    submissions: AtomicU64,
}

/// The counters at one moment; differences between two moments with `since`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TrafficCount {
    pub uploaded_bytes: u64,
    pub uploads: u64,
    pub read_back_bytes: u64,
    /// Buffers mapped on the host: each one waits for the device to finish what was submitted.
    pub read_backs: u64,
    pub submissions: u64,
}

impl Traffic {
    pub fn upload(&self, bytes: usize) {
        self.uploaded_bytes.fetch_add(bytes as u64, Relaxed);
        self.uploads.fetch_add(1, Relaxed);
    }

    pub fn read_back(&self, bytes: u64) {
        self.read_back_bytes.fetch_add(bytes, Relaxed);
        self.read_backs.fetch_add(1, Relaxed);
    }

    pub fn submission(&self) {
        self.submissions.fetch_add(1, Relaxed);
    }

    pub fn count(&self) -> TrafficCount {
        TrafficCount {
            uploaded_bytes: self.uploaded_bytes.load(Relaxed),
            uploads: self.uploads.load(Relaxed),
            read_back_bytes: self.read_back_bytes.load(Relaxed),
            read_backs: self.read_backs.load(Relaxed),
            submissions: self.submissions.load(Relaxed),
        }
    }
}

impl TrafficCount {
    /// What crossed since `earlier`.
    pub fn since(&self, earlier: &TrafficCount) -> TrafficCount {
        TrafficCount {
            uploaded_bytes: self.uploaded_bytes.saturating_sub(earlier.uploaded_bytes),
            uploads: self.uploads.saturating_sub(earlier.uploads),
            read_back_bytes: self.read_back_bytes.saturating_sub(earlier.read_back_bytes),
            read_backs: self.read_backs.saturating_sub(earlier.read_backs),
            submissions: self.submissions.saturating_sub(earlier.submissions),
        }
    }

    /// The sum of two counts (a resumed run's earlier part and this process's).
    pub fn plus(&self, other: &TrafficCount) -> TrafficCount {
        TrafficCount {
            uploaded_bytes: self.uploaded_bytes + other.uploaded_bytes,
            uploads: self.uploads + other.uploads,
            read_back_bytes: self.read_back_bytes + other.read_back_bytes,
            read_backs: self.read_backs + other.read_backs,
            submissions: self.submissions + other.submissions,
        }
    }

    /// Each counter per step, over `steps` steps.
    pub fn per(&self, steps: u64) -> [f64; 5] {
        let s = steps.max(1) as f64;
        [self.uploaded_bytes, self.uploads, self.read_back_bytes, self.read_backs, self.submissions].map(|c| c as f64 / s)
    }
}
