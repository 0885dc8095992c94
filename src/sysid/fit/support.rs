//! When a candidate is supported over the model: the criterion's margin and chance variation, the
//! share of the excess, significance, and the cross-validation over the three folds that chooses among
//! a round's best.

use super::*;

impl<'a> Searcher<'a> {
    /// Whether `c` is supported over `model`: the criterion falls by the margin and the round's chance
    /// variation, and by `min_share` of the model's excess over the noise.
    pub fn supported(&self, model: &Model, c: &Candidate) -> bool {
        let gain = model.criterion - c.criterion;
        self.supported_by(c, gain, self.excess(model), self.chance, None)
    }

    /// The model's held-out chi-square above what the noise alone gives.
    pub(super) fn excess(&self, model: &Model) -> f64 {
        let expected = (self.n_held * self.sigma.len()) as f64;
        (model.chi2_held - expected).max(0.0)
    }

    /// [`Searcher::supported`] from a criterion `gain` over the model, the model's `excess` and the
    /// chance variation of the criterion, on whichever held-out samples they were measured.
    ///
    /// The share asked of the excess keeps a flexible effect from winning on whatever structure a
    /// replay through contact leaves; but a real robot also differs from any model in ways no
    /// candidate names (servo structure, sensor conventions), and then a real effect removes a small
    /// share of a large excess. So an effect whose gain repeats on each of the three folds' disjoint
    /// held-out segments (`fold_gains`, each above the margin and the round's chance variation) is
    /// supported whatever its share: structure that only chance put in one split does not repeat.
    pub(super) fn supported_by(&self, c: &Candidate, gain: f64, excess: f64, chance: f64, fold_gains: Option<&[f64]>) -> bool {
        let e = c.effect.effect();
        let size = e
            .params()
            .iter()
            .zip(&c.effect.values)
            .zip(e.null())
            .map(|((p, v), n)| (v - n).abs() / (p.upper - p.lower))
            .fold(0.0, f64::max);
        let share = gain > self.cfg.min_share * excess;
        let repeats = self.cfg.consistent_folds
            && fold_gains.is_some_and(|g| g.len() == 3 && g.iter().all(|x| *x > self.cfg.margin + self.chance));
        gain > self.cfg.margin + chance && (share || repeats) && size > self.cfg.resolution && self.significant(c)
    }

    /// At least one of the candidate's parameters differs from "no effect" by `significance` standard
    /// deviations.
    pub(super) fn significant(&self, c: &Candidate) -> bool {
        let null = c.effect.effect().null();
        c.effect.values.iter().zip(null).zip(&c.uncertainty).any(|((v, n), u)| (v - n).abs() > self.cfg.significance * u)
    }

    /// Sets the held-out samples to fold `fold`.
    pub(super) fn hold_out(&mut self, fold: i64) {
        self.held = held_out(&self.replay.t, self.cfg.segment, fold);
        self.n_held = self.held.iter().filter(|h| **h).count().max(1);
    }

    /// The round's choice by cross-validation: the best `cross_validated` candidates of `ranked` are
    /// fitted again with each other fold held out; their three held-out criteria together, against
    /// the model's, decide. Returns the best supported one; records every gain in `ranked`.
    pub(super) fn cross_validate(&mut self, model: &Model, ranked: &mut [Candidate]) -> anyhow::Result<Option<Candidate>> {
        let top = self.cfg.cross_validated.min(ranked.len());
        let labels: Vec<String> = ranked[..top].iter().map(|c| c.effect.label()).collect();
        let mut total: Vec<f64> = ranked[..top].iter().map(|c| c.criterion).collect();
        let mut per_fold: Vec<Vec<f64>> = ranked[..top].iter().map(|c| vec![model.criterion - c.criterion]).collect();
        let (mut base, mut excess) = (model.criterion, self.excess(model));
        let mut folds = Vec::new();
        for fold in (0..3).filter(|f| *f != MAIN_FOLD) {
            self.hold_out(fold);
            let mut m = model.clone();
            self.rescore(&mut m);
            base += m.criterion;
            excess += self.excess(&m);
            folds.push((m.criterion, self.round(&m, Some(&labels))));
        }
        self.hold_out(MAIN_FOLD);
        for (fold_base, r) in folds {
            let r = r?;
            for ((t, g), label) in total.iter_mut().zip(per_fold.iter_mut()).zip(&labels) {
                let c = r.iter().find(|c| c.effect.label() == *label).map_or(f64::INFINITY, |c| c.criterion);
                *t += c;
                g.push(fold_base - c);
            }
        }
        for ((c, t), g) in ranked.iter_mut().zip(&total).zip(&per_fold) {
            c.cross_validated_gain = Some(base - t);
            c.fold_gains = Some(g.clone());
        }
        let mut order: Vec<usize> = (0..top).collect();
        order.sort_by(|a, b| total[*a].total_cmp(&total[*b]));
        Ok(order
            .into_iter()
            .find(|i| self.supported_by(&ranked[*i], base - total[*i], excess, self.chance_all, Some(&per_fold[*i])))
            .map(|i| ranked[i].clone()))
    }
}
