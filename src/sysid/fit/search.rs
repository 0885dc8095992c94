//! The rounds of the search: every candidate fitted on top of the current model on grids that narrow
//! around the best point, the nested tests of multi-parameter effects, and the whole search from the
//! nuisances to the backfit.

use super::*;
use crate::sysid::effect::library;
use crate::sysid::reality::joint_dof;

pub(super) struct Work {
    effect: Box<dyn Effect>,
    joint: Option<String>,
    sensor: bool,
    /// Points tried in the current grid and their training chi-square.
    grid: Vec<Vec<f64>>,
    scores: Vec<f64>,
    best: Vec<f64>,
    step: Vec<f64>,
}

impl Work {
    /// The model `base` plus this candidate at `values`.
    fn with(&self, base: &[EffectInstance], values: &[f64]) -> Vec<EffectInstance> {
        let mut all = base.to_vec();
        all.push(EffectInstance { name: self.effect.name().into(), joint: self.joint.clone(), values: values.to_vec() });
        all
    }
}

pub(super) fn linspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if n <= 1 {
        return vec![0.5 * (lo + hi)];
    }
    (0..n).map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64).collect()
}

pub(super) fn cartesian(axes: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut out = vec![Vec::new()];
    for a in axes {
        out = out.iter().flat_map(|p| a.iter().map(move |x| [p.clone(), vec![*x]].concat())).collect();
    }
    out
}

impl<'a> Searcher<'a> {
    /// The replay of each candidate at its values on top of `base`, in one batch; a sensor-only
    /// effect leaves the dynamics as they are, so it gets the base's simulation.
    pub(super) fn simulate_each(
        &mut self,
        items: &[(&Work, &[f64])],
        base: &[EffectInstance],
        base_sim: &Signals,
    ) -> anyhow::Result<Vec<Option<Signals>>> {
        let mut batch = Vec::new();
        for (w, values) in items.iter().filter(|(w, _)| !w.sensor) {
            batch.push(params_of(self.replay, &self.nominal, &w.with(base, values))?);
        }
        let mut sims = self.simulate(&batch).into_iter();
        Ok(items.iter().map(|(w, _)| if w.sensor { Some(base_sim.clone()) } else { sims.next().unwrap() }).collect())
    }

    /// Joints ranked by how much of the current model's training chi-square sits in them.
    pub(super) fn worst_joints(&self, model: &Model) -> Vec<String> {
        let n = self.replay.layout.joints;
        let mut score = vec![0.0; n];
        for (i, (m, p)) in self.replay.measured.iter().zip(&model.predicted).enumerate() {
            if self.held[i] {
                continue;
            }
            for (c, g) in self.replay.layout.group.iter().enumerate() {
                if *g < 3 {
                    let r = (m[c] - p[c]) / self.sigma[c];
                    if r.is_finite() {
                        score[c % n] += r * r;
                    }
                }
            }
        }
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|a, b| score[*b].total_cmp(&score[*a]));
        let names: Vec<String> = self.replay.layout.names[..n].iter().map(|s| s.trim_start_matches("q.").to_string()).collect();
        order.into_iter().map(|k| names[k].clone()).collect()
    }

    /// One round: every candidate fitted on top of `base`, ranked by the criterion.
    pub fn round(&mut self, base: &Model, only: Option<&[String]>) -> anyhow::Result<Vec<Candidate>> {
        let joints = self.worst_joints(base);
        let mut work = Vec::new();
        // With the wrench's offset a nuisance, a sensor bias is that offset under another name.
        // A nuisance is fitted only when asked for by name (the stage before the rounds).
        let searched = |e: &dyn Effect| {
            e.searched()
                && (!e.nuisance() || only.is_some())
                && !(self.cfg.wrench_offset_nuisance && e.name() == "force_sensor_bias")
        };
        for e in library().into_iter().filter(|e| searched(e.as_ref())) {
            // A round told which candidates to fit takes their joints from their labels.
            let per_joint = if only.is_some() { joints.len() } else { self.cfg.joints_per_effect };
            let targets: Vec<Option<String>> = match e.scope() {
                Scope::Global => vec![None],
                Scope::ArmJoint => joints.iter().take(per_joint).map(|j| Some(j.clone())).collect(),
            };
            for joint in targets {
                if base.effects.iter().any(|b| b.name == e.name() && b.joint == joint) {
                    continue;
                }
                let label = EffectInstance { name: e.name().into(), joint: joint.clone(), values: Vec::new() }.label();
                if only.is_some_and(|o| !o.contains(&label)) {
                    continue;
                }
                let specs = e.params();
                let fixed = self.fixed_values(&label, specs.len());
                // The grid's density follows the parameters actually searched (the nested tests hold
                // some at "no effect").
                let free = fixed.iter().filter(|f| f.is_none()).count();
                let n = if free <= 1 { self.cfg.grid } else { self.cfg.grid_2d };
                let axes: Vec<Vec<f64>> = specs
                    .iter()
                    .zip(&fixed)
                    .map(|(s, f)| f.map(|v| vec![v]).unwrap_or_else(|| linspace(s.lower, s.upper, n)))
                    .collect();
                let step = specs
                    .iter()
                    .zip(&fixed)
                    .map(|(s, f)| if f.is_some() { 0.0 } else { (s.upper - s.lower) / (n - 1).max(1) as f64 })
                    .collect();
                let sensor = sensor_only(self.replay, &self.nominal, e.as_ref());
                let effect = crate::sysid::effect::find(e.name()).expect("from the library");
                work.push(Work { effect, joint, sensor, grid: cartesian(&axes), scores: Vec::new(), best: Vec::new(), step });
            }
        }
        let base_params = params_of(self.replay, &self.nominal, &base.effects)?;
        let base_sim = {
            // The base model's simulation without its sensor effects, for the sensor-only candidates.
            let sim = self
                .simulate(&[base_params])
                .pop()
                .flatten()
                .ok_or_else(|| anyhow::anyhow!("the solver failed replaying the model"))?;
            sim
        };
        for pass in 0..=self.cfg.refine_rounds {
            (self.progress)(&format!(
                "round {}: grid {} of {}",
                self.rounds_done(base) + 1,
                pass + 1,
                self.cfg.refine_rounds + 1
            ));
            self.evaluate(&mut work, &base.effects, &base_params, &base_sim)?;
            if pass == self.cfg.refine_rounds {
                break;
            }
            for w in work.iter_mut() {
                let specs = w.effect.params();
                let r = self.cfg.refine_points;
                let free = w.step.iter().filter(|s| **s != 0.0).count();
                let axes: Vec<Vec<f64>> = specs
                    .iter()
                    .enumerate()
                    .map(|(k, s)| {
                        let (lo, hi) = ((w.best[k] - w.step[k]).max(s.lower), (w.best[k] + w.step[k]).min(s.upper));
                        if w.step[k] == 0.0 {
                            return vec![w.best[k]];
                        }
                        linspace(lo, hi, if free <= 1 { r } else { r.min(5) })
                    })
                    .collect();
                w.step = axes.iter().map(|a| if a.len() > 1 { a[1] - a[0] } else { 0.0 }).collect();
                w.grid = cartesian(&axes);
            }
        }
        // The optimum of a parabola through the best point and its neighbours, per parameter.
        let mut finals = Vec::new();
        for w in work.iter_mut() {
            let specs = w.effect.params();
            let mut opt = w.best.clone();
            let mut curv = vec![0.0; specs.len()];
            for k in 0..specs.len() {
                let line: Vec<(f64, f64)> = w
                    .grid
                    .iter()
                    .zip(&w.scores)
                    .filter(|(p, _)| (0..specs.len()).all(|m| m == k || (p[m] - w.best[m]).abs() < 1e-12))
                    .map(|(p, s)| (p[k], *s))
                    .collect();
                if let Some((x, a)) = parabola(&line, w.best[k]) {
                    opt[k] = x.clamp(specs[k].lower, specs[k].upper);
                    curv[k] = a;
                }
            }
            finals.push((opt, curv));
        }
        let mut out = Vec::new();
        let at_vertex: Vec<(&Work, &[f64])> = work.iter().zip(&finals).map(|(w, (opt, _))| (w, opt.as_slice())).collect();
        let mut sims = self.simulate_each(&at_vertex, &base.effects, &base_sim)?.into_iter();
        let n_train = self.held.iter().filter(|h| !**h).count().max(1) as f64;
        // The parabola's vertex is a guess from five points: where a replay through contact makes the
        // minimum sharper than a parabola (a grasp that only holds near the true value), the vertex
        // lands beside it. It is kept only where it fits the training data at least as well as the
        // best point simulated; otherwise that point is the estimate.
        let mut fitted = Vec::new();
        let mut retry = Vec::new();
        for (i, (w, (opt, curv))) in work.iter().zip(finals).enumerate() {
            let sim = sims.next().unwrap();
            let all = w.with(&base.effects, &opt);
            let score = sim.as_ref().map_or(f64::INFINITY, |sim| self.chi2(&through_sensors(self.replay, sim, &all), false));
            let best_score = w.scores.iter().copied().fold(f64::INFINITY, f64::min);
            if best_score < score && opt != w.best {
                retry.push(i);
                fitted.push((w.best.clone(), curv, None));
            } else {
                fitted.push((opt, curv, sim));
            }
        }
        let at_best: Vec<(&Work, &[f64])> = retry.iter().map(|&i| (&work[i], work[i].best.as_slice())).collect();
        for (&i, sim) in retry.iter().zip(self.simulate_each(&at_best, &base.effects, &base_sim)?) {
            fitted[i].2 = sim;
        }
        for (w, (opt, curv, sim)) in work.iter().zip(fitted) {
            let Some(sim) = sim else { continue };
            let all = w.with(&base.effects, &opt);
            let inst = all.last().unwrap().clone();
            let predicted = through_sensors(self.replay, &sim, &all);
            let chi2_train = self.chi2(&predicted, false);
            let chi2_held = self.chi2(&predicted, true);
            // chi2 rises by 1 at one standard deviation when the residuals are white with the assumed
            // noise; scaled up by the reduced chi-square where the model still misses something.
            // Residuals correlated in time carry fewer independent samples: the AR(1) factor
            // (1 + rho) / (1 - rho) of the lag-one autocorrelation widens the interval accordingly.
            let rho = lag_one(&self.replay.measured, &predicted, &self.sigma).clamp(0.0, 0.99);
            let reduced = (chi2_train / (n_train * self.sigma.len() as f64)).max(1.0) * (1.0 + rho) / (1.0 - rho);
            let uncertainty = curv.iter().map(|a| if *a > 0.0 { (reduced / a).sqrt() } else { f64::INFINITY }).collect();
            let k: usize = all.iter().map(|e| e.values.len()).sum();
            out.push(Candidate {
                effect: inst,
                uncertainty,
                chi2_train,
                chi2_held,
                criterion: self.criterion(chi2_held, k),
                predicted,
                cross_validated_gain: None,
                fold_gains: None,
            });
        }
        out.sort_by(|a, b| a.criterion.total_cmp(&b.criterion));
        Ok(out)
    }

    pub(super) fn fixed_values(&self, label: &str, n: usize) -> Vec<Option<f64>> {
        self.fixed.iter().find(|(l, _)| l == label).map(|(_, v)| v.clone()).unwrap_or_else(|| vec![None; n])
    }

    /// Nested tests of a multi-parameter effect: each parameter in turn is held at "no effect", the
    /// others either kept at their joint fit or refitted, whichever predicts the held-out data better;
    /// where that costs less than the margin (after the criterion's saving of one parameter), the data
    /// do not determine the parameter and it stays at "no effect". Keeping the others matters where the
    /// training data are rough: a refit from a coarse grid can land beside the joint fit's value and
    /// make an irrelevant parameter look needed.
    pub(super) fn prune(&mut self, base: &Model, b: Candidate) -> anyhow::Result<Candidate> {
        let e = b.effect.effect();
        let null = e.null();
        let mut best = b;
        let mut held: Vec<Option<f64>> = vec![None; null.len()];
        loop {
            let free: Vec<usize> = (0..null.len()).filter(|k| held[*k].is_none()).collect();
            if free.len() <= 1 {
                return Ok(best);
            }
            let mut pick: Option<(usize, Candidate)> = None;
            for &k in &free {
                let mut h = held.clone();
                h[k] = Some(null[k]);
                let label = best.effect.label();
                self.fixed = vec![(label.clone(), h)];
                let r = self.round(base, Some(std::slice::from_ref(&label)));
                self.fixed.clear();
                let refit = r?.into_iter().next();
                let kept = self.kept_at_null(base, &best, k)?;
                let Some(mut c) = [refit, kept].into_iter().flatten().min_by(|a, b| a.criterion.total_cmp(&b.criterion)) else {
                    continue;
                };
                let saved = (self.n_held as f64).ln() * (null.len() - free.len() + 1) as f64;
                c.criterion -= saved;
                for (i, u) in c.uncertainty.iter_mut().enumerate() {
                    if i == k || held[i].is_some() {
                        *u = f64::NAN;
                    }
                }
                if c.criterion <= best.criterion + self.cfg.margin && pick.as_ref().is_none_or(|(_, p)| c.criterion < p.criterion)
                {
                    pick = Some((k, c));
                }
            }
            match pick {
                Some((k, c)) => {
                    held[k] = Some(null[k]);
                    best = c;
                }
                None => return Ok(best),
            }
        }
    }

    /// `c` with its parameter `k` set to "no effect" and the others as fitted.
    pub(super) fn kept_at_null(&mut self, base: &Model, c: &Candidate, k: usize) -> anyhow::Result<Option<Candidate>> {
        let mut effect = c.effect.clone();
        effect.values[k] = effect.effect().null()[k];
        let Some(m) = self.try_model(&[base.effects.clone(), vec![effect.clone()]].concat())? else { return Ok(None) };
        Ok(Some(Candidate {
            effect,
            uncertainty: c.uncertainty.clone(),
            chi2_train: self.chi2(&m.predicted, false),
            chi2_held: m.chi2_held,
            criterion: m.criterion,
            predicted: m.predicted,
            cross_validated_gain: None,
            fold_gains: None,
        }))
    }

    pub(super) fn rounds_done(&self, base: &Model) -> usize {
        base.effects.len()
    }

    /// Scores every grid point of every candidate (one batch for all that need the simulator).
    pub(super) fn evaluate(
        &mut self,
        work: &mut [Work],
        base: &[EffectInstance],
        base_params: &Params<f32>,
        base_sim: &Signals,
    ) -> anyhow::Result<()> {
        let mut batch = Vec::new();
        for w in work.iter() {
            if w.sensor {
                continue;
            }
            for point in &w.grid {
                let inst = EffectInstance { name: w.effect.name().into(), joint: w.joint.clone(), values: point.clone() };
                let mut p = *base_params;
                let dof = match &inst.joint {
                    Some(j) => Some(joint_dof(&self.replay.scene, j).map_err(|m| anyhow::anyhow!(m))?),
                    None => None,
                };
                w.effect.apply(&Ctx { scene: &self.replay.scene, physics_dt: self.replay.h }, dof, &inst.values, &mut p);
                batch.push(p);
            }
        }
        let mut sims = self.simulate(&batch).into_iter();
        for w in work.iter_mut() {
            w.scores.clear();
            for point in &w.grid {
                let sim = if w.sensor { Some(base_sim.clone()) } else { sims.next().unwrap() };
                let score = match sim {
                    None => f64::INFINITY,
                    Some(sim) => {
                        let pred = through_sensors(self.replay, &sim, &w.with(base, point));
                        self.chi2(&pred, false)
                    }
                };
                w.scores.push(score);
            }
            let i = (0..w.scores.len()).min_by(|a, b| w.scores[*a].total_cmp(&w.scores[*b])).unwrap_or(0);
            w.best = w.grid[i].clone();
        }
        Ok(())
    }

    /// The whole search: rounds until no candidate is supported or `max_effects` are in.
    pub fn run(&mut self, start: &[EffectInstance]) -> anyhow::Result<Search> {
        self.weigh_by(start)?;
        let baseline = self.model(start)?;
        let nuisances = self.nuisance_stage(&baseline)?;
        let mut model = with_fitted(&baseline, &nuisances);
        if !nuisances.is_empty() {
            self.weigh_by(&model.effects)?;
            self.rescore(&mut model);
        }
        // The model the rounds start from: the baseline's effects and the nuisances.
        let start = &model.effects.clone();
        let mut rounds = Vec::new();
        let (mut chance, mut start_criterion) = (Vec::new(), Vec::new());
        while model.effects.len() - start.len() < self.cfg.max_effects {
            // A new model: none of the last round's hypotheses comes again.
            self.memo.clear();
            // Every criterion a round compares is weighed by the spread of the model it starts from.
            if !rounds.is_empty() {
                self.weigh_by(&model.effects)?;
                self.rescore(&mut model);
            }
            chance.push(self.chance);
            start_criterion.push(model.criterion);
            // A sensor effect needs no simulation, so later rounds try every one whatever its rank
            // before: one that explained little beside a larger effect can be what remains after it.
            let mut only: Option<Vec<String>> = rounds.last().map(|r: &Vec<Candidate>| {
                r.iter()
                    .enumerate()
                    .filter(|(i, c)| {
                        *i <= self.cfg.later_candidates || sensor_only(self.replay, &self.nominal, c.effect.effect().as_ref())
                    })
                    .map(|(_, c)| c.effect.label())
                    .collect()
            });
            // Where the residual sits moves once an effect is in the model (a delay's lag at the
            // shoulders hid a damping at the elbow, whose joint the first round never searched), so
            // the per-joint candidates at the new model's worst joints come again whatever their rank.
            if let Some(o) = only.as_mut() {
                for joint in self.worst_joints(&model).into_iter().take(self.cfg.joints_per_effect) {
                    for e in library().into_iter().filter(|e| e.searched() && matches!(e.scope(), Scope::ArmJoint)) {
                        let label =
                            EffectInstance { name: e.name().into(), joint: Some(joint.clone()), values: Vec::new() }.label();
                        if !o.contains(&label) {
                            o.push(label);
                        }
                    }
                }
            }
            let mut ranked = self.round(&model, only.as_deref())?;
            let best = if self.cfg.cross_validated > 0 {
                self.cross_validate(&model, &mut ranked)?
            } else {
                ranked.iter().find(|c| self.supported(&model, c)).cloned()
            };
            rounds.push(ranked);
            let Some(b) = best else { break };
            let label = b.effect.label();
            let pruned = if b.effect.values.len() > 1 { self.prune(&model, b.clone())? } else { b.clone() };
            // What the nested tests leave must still be supported on its own (a cabinet offset whose
            // along-the-bar part alone remains is not).
            let gain = model.criterion - pruned.criterion;
            if pruned.effect.values != b.effect.values
                && !self.supported_by(&pruned, gain, self.excess(&model), self.chance, b.fold_gains.as_deref())
            {
                break;
            }
            let b = Candidate { cross_validated_gain: b.cross_validated_gain, fold_gains: b.fold_gains.clone(), ..pruned };
            if let Some(c) = rounds.last_mut().and_then(|r| r.iter_mut().find(|c| c.effect.label() == label)) {
                *c = b.clone();
            }
            let mut effects = model.effects.clone();
            effects.push(b.effect.clone());
            model = Model { effects, predicted: b.predicted, chi2_held: b.chi2_held, criterion: b.criterion };
        }
        self.backfit(start, &mut model, &mut rounds)?;
        let weighed_by_final = rounds.len() != model.effects.len() - start.len();
        // The replay spread of the final model, for the report (the last round was weighed by it
        // unless the search stopped at `max_effects`).
        let last = if weighed_by_final { None } else { self.ensemble(&model.effects)? };
        let var = last.as_ref().map(|e| &e.var).or(self.spread.as_ref());
        let spread = match var {
            Some(v) => {
                (0..self.sigma.len()).map(|c| (v.iter().map(|s| s[c]).sum::<f64>() / v.len().max(1) as f64).sqrt()).collect()
            }
            None => vec![0.0; self.sigma.len()],
        };
        let spread_var = var.cloned();
        // The report shows what the fit scored: each model's prediction with its own calibration.
        let mut baseline = baseline;
        baseline.predicted = self.as_scored(&baseline.predicted).0;
        let (predicted, calibration) = self.as_scored(&model.predicted);
        model.predicted = predicted;
        Ok(Search {
            calibration,
            sigma: self.sigma.clone(),
            spread,
            spread_var,
            chance,
            start_criterion,
            held: self.held.clone(),
            baseline,
            nuisances,
            rounds,
            model,
            rollouts: self.rollouts,
        })
    }
}

/// Least-squares parabola `a (x - x0)^2 + c` through the points nearest `best`; `(x0, a)` if it opens
/// upwards.
pub(super) fn parabola(points: &[(f64, f64)], best: f64) -> Option<(f64, f64)> {
    let mut p: Vec<(f64, f64)> = points.iter().copied().filter(|(_, s)| s.is_finite()).collect();
    p.sort_by(|a, b| (a.0 - best).abs().total_cmp(&(b.0 - best).abs()));
    p.truncate(5);
    if p.len() < 3 {
        return None;
    }
    // Fit s = A x^2 + B x + C in coordinates centred on `best`.
    let mut m = [[0.0f64; 4]; 3];
    for (x, s) in &p {
        let u = x - best;
        let row = [u * u, u, 1.0];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += row[i] * row[j];
            }
            m[i][3] += row[i] * s;
        }
    }
    // Gaussian elimination.
    for i in 0..3 {
        let piv = (i..3).max_by(|a, b| m[*a][i].abs().total_cmp(&m[*b][i].abs()))?;
        m.swap(i, piv);
        if m[i][i].abs() < 1e-300 {
            return None;
        }
        let pivot = m[i];
        for (r, row) in m.iter_mut().enumerate() {
            if r != i {
                let f = row[i] / pivot[i];
                for c in i..4 {
                    row[c] -= f * pivot[c];
                }
            }
        }
    }
    let (a, b) = (m[0][3] / m[0][0], m[1][3] / m[1][1]);
    if !(a > 0.0) {
        return None;
    }
    let span = p.iter().map(|(x, _)| (x - best).abs()).fold(0.0, f64::max);
    let x0 = (-b / (2.0 * a)).clamp(-span, span);
    Some((best + x0, a))
}
