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
