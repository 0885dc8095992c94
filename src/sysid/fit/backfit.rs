//! Backfitting: once the search ends, each effect chosen before the last is fitted again beside the
//! ones chosen after it.

use super::*;

impl<'a> Searcher<'a> {
    /// Each effect chosen before the last was fitted without the ones chosen after it, and took on
    /// what they explain where the two overlap (a drawer friction fitted before the actuator's delay
    /// absorbs part of the delay's lag in the pull). Once the search ends, each such effect is fitted
    /// again with all the others in the model, and the refit kept where it predicts the held-out data
    /// better. Only one-parameter effects: the nested tests of a multi-parameter one have settled
    /// which of its parameters the data determine, and a refit of all would undo them.
    pub(super) fn backfit(
        &mut self,
        start: &[EffectInstance],
        model: &mut Model,
        rounds: &mut [Vec<Candidate>],
    ) -> anyhow::Result<()> {
        let added = model.effects.len() - start.len();
        for r in 0..added.saturating_sub(1) {
            let k = start.len() + r;
            if model.effects[k].values.len() != 1 {
                continue;
            }
            let label = model.effects[k].label();
            let others: Vec<EffectInstance> =
                model.effects.iter().enumerate().filter(|(i, _)| *i != k).map(|(_, e)| e.clone()).collect();
            let Some(base) = self.try_model(&others)? else { continue };
            let Some(c) = self.round(&base, Some(std::slice::from_ref(&label)))?.into_iter().next() else { continue };
            if c.criterion >= model.criterion {
                continue;
            }
            let mut effects = model.effects.clone();
            effects[k] = c.effect.clone();
            let Some(m) = self.try_model(&effects)? else { continue };
            if let Some(chosen) = rounds[r].iter_mut().find(|x| x.effect.label() == label) {
                chosen.effect = c.effect.clone();
                chosen.uncertainty = c.uncertainty.clone();
            }
            *model = m;
        }
        Ok(())
    }
}
