//! The nuisance stage: the robot's servo and sensor properties that every model of it shares, fitted
//! before the effects and never named as one.

use super::*;
use crate::sysid::effect::library;

impl<'a> Searcher<'a> {
    /// Fits each nuisance ([`Effect::nuisance`]) on top of `base`, in library order, and keeps those
    /// whose held-out criterion falls by the margin and the criterion's chance variation, at a value
    /// `significance` standard deviations from none. No share of the excess is asked: a nuisance
    /// absorbs part of a mismatch, which is what it is for.
    pub(super) fn nuisance_stage(&mut self, base: &Model) -> anyhow::Result<Vec<Candidate>> {
        let mut kept: Vec<Candidate> = Vec::new();
        for e in library().into_iter().filter(|e| e.searched() && e.nuisance()) {
            let model = with_fitted(base, &kept);
            let label = EffectInstance { name: e.name().into(), joint: None, values: Vec::new() }.label();
            let Some(c) = self.round(&model, Some(std::slice::from_ref(&label)))?.into_iter().next() else { continue };
            let gain = model.criterion - c.criterion;
            (self.progress)(&format!("nuisance {label}: {:?}, criterion gain {gain:.1}", c.effect.values));
            if gain > self.cfg.margin + self.chance && self.significant(&c) {
                kept.push(c);
            }
        }
        Ok(kept)
    }
}
