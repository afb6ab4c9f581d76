//! `host-trainer distill`: expert iteration (DAgger) from the rollout reference into a trained
//! Q-network, for the policy that flies recharge missions.
//!
//! Each round flies missions of the training stream with the current network (greedy, through
//! the shield), asks the rollout reference ([`crate::rollout`], Tour base) what it would do in
//! every state the network visits, adds those states and the expert's actions to the data of
//! the earlier rounds, and fine-tunes the network on all of it with a large-margin loss over the
//! legal actions (Hester et al.'s DQfD supervised term, without the TD part):
//!
//! `L(s) = max over legal a of [Q(s, a) + m · (a ≠ a*)] − Q(s, a*)`
//!
//! which is zero once the expert's action `a*` leads every other legal action by the margin
//! `m`, and otherwise lowers the offender and raises `a*`. Only the greedy action flies, so
//! the Q-values need not stay Q-values; the loss moves them no more than the ranking needs.
//! After each round the network flies the validation stream's missions; the round with the
//! lowest objective `age + λ power` is kept (round 0 is the network as given, so distillation
//! never returns a worse network on validation than it got). Nothing here looks at the test
//! stream.
//!
//! The output is an f32 model blob (what `export` writes beside an integer blob), which
//! `export --checkpoint` quantises and `eval --policy dqn:` reads.

use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use policy_core::policy::Policy;
use policy_core::rng::Pcg32;
use policy_core::{Action, Deployment, EpisodeMode, Metrics, Starts, World};
use serde::Serialize;

use crate::dqn::linalg::matmul;
use crate::dqn::mlp::Workspace;
use crate::dqn::Mlp;
use crate::dqn_policy::DqnPolicy;
use crate::rollout::{Base, Rollout};
use host_common::seeds::{episode_seed, Stream};

/// Settings of a distillation run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DistillSettings {
    /// Reward weight of power (the rollout's cost and the validation objective).
    pub lambda: f32,
    /// Length of the missions flown for data and validation.
    pub mission_slots: u32,
    /// DAgger rounds (each: fly, label, fine-tune, validate).
    pub rounds: u32,
    /// Training missions flown per round.
    pub missions_per_round: u32,
    /// Validation missions after each round (of `validation_slots` slots).
    pub validation_missions: u32,
    /// Length of the validation missions.
    pub validation_slots: u32,
    /// Passes over the aggregated data per round.
    pub epochs: u32,
    /// Minibatch size.
    pub batch_size: usize,
    /// Adam learning rate.
    pub learning_rate: f32,
    /// Margin `m` of the loss.
    pub margin: f32,
    /// The loss: [`Loss::Margin`] on the expert's action, or [`Loss::Costs`] on every legal
    /// action's simulated cost.
    pub loss: Loss,
    /// `kappa` of [`Loss::Costs`]: Q-value difference per unit of simulated cost.
    pub cost_scale: f32,
    /// Look-ahead of the rollout reference (slots).
    pub horizon: u32,
    /// Master seed: training missions (from index 1 000 000 of the training stream, clear of
    /// what `train` flies), validation missions and the minibatch order.
    pub seed: u64,
    /// Threads for flying and labelling.
    pub jobs: usize,
}

impl Default for DistillSettings {
    fn default() -> Self {
        Self {
            lambda: 25.0,
            mission_slots: 200,
            rounds: 3,
            missions_per_round: 100,
            validation_missions: 10,
            validation_slots: 2000,
            epochs: 4,
            batch_size: 64,
            learning_rate: 1e-4,
            margin: 0.1,
            loss: Loss::Costs,
            cost_scale: 0.05,
            horizon: crate::rollout::DEFAULT_HORIZON,
            seed: 1,
            jobs: 2,
        }
    }
}

impl DistillSettings {
    fn validate(&self) -> Result<()> {
        if !(self.lambda.is_finite() && self.lambda >= 0.0) {
            bail!("--lambda must be a finite number >= 0, got {}", self.lambda);
        }
        if self.mission_slots == 0 || self.validation_slots == 0 {
            bail!("mission lengths must be at least 1 slot");
        }
        if self.missions_per_round == 0 || self.validation_missions == 0 {
            bail!("--missions and --validation-missions must be at least 1");
        }
        if self.batch_size == 0 {
            bail!("--batch-size must be at least 1");
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            bail!("--learning-rate must be a positive number");
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            bail!("--margin must be a finite number >= 0");
        }
        if !(self.cost_scale.is_finite() && self.cost_scale > 0.0) {
            bail!("--cost-scale must be a positive number");
        }
        if self.horizon == 0 {
            bail!("--horizon must be at least 1 slot");
        }
        Ok(())
    }
}

/// What the network is fitted to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Loss {
    /// The large-margin loss on the rollout's chosen action (module docs).
    Margin,
    /// Every legal action's Q-value difference to the rollout's choice fitted, squared, to
    /// `-kappa` times the difference of their simulated costs: near-ties in the rollout's
    /// costs stay near-ties, where a label would pick one of them.
    Costs,
}

impl Loss {
    /// Parses `margin` or `costs`.
    pub fn parse(s: &str) -> Result<Loss> {
        match s {
            "margin" => Ok(Loss::Margin),
            "costs" => Ok(Loss::Costs),
            o => bail!("unknown loss `{o}` (expected margin or costs)"),
        }
    }
}

/// States with the expert's action: observations `[n][obs_dim]`, legal flags `[n][n_actions]`,
/// the simulated cost of every legal action `[n][n_actions]` (NaN where illegal).
#[derive(Clone, Debug, Default)]
pub struct Dataset {
    obs_dim: usize,
    n_actions: usize,
    obs: Vec<f32>,
    legal: Vec<bool>,
    expert: Vec<u32>,
    costs: Vec<f32>,
}

impl Dataset {
    fn new(obs_dim: usize, n_actions: usize) -> Self {
        Self {
            obs_dim,
            n_actions,
            ..Self::default()
        }
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        self.expert.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.expert.is_empty()
    }

    fn append(&mut self, o: Dataset) {
        self.costs.extend(o.costs);
        self.obs.extend(o.obs);
        self.legal.extend(o.legal);
        self.expert.extend(o.expert);
    }
}

/// What one round did.
#[derive(Clone, Debug, Serialize)]
pub struct Round {
    /// 0: the network as given (validated only).
    pub round: u32,
    /// Samples after this round's collection.
    pub samples: usize,
    /// Of this round's visited states, the fraction where the network (before fine-tuning)
    /// took the expert's action.
    pub agreement_before: Option<f64>,
    /// Mean margin loss over the last epoch.
    pub loss: Option<f64>,
    /// Validation missions: ergodic age, power (mW) and `age + λ power`.
    pub age: f64,
    /// Validation power (mW).
    pub power_mw: f64,
    /// Validation objective.
    pub objective: f64,
    /// Wall time of the round (s).
    pub wall_s: f64,
}

/// The outcome: every round, the one kept.
#[derive(Clone, Debug, Serialize)]
pub struct DistillReport {
    /// The settings.
    pub settings: DistillSettings,
    /// Per round.
    pub rounds: Vec<Round>,
    /// The round whose network was written.
    pub kept: u32,
}

fn mission_world(dep: &Deployment, slots: u32, lambda: f32) -> Result<World> {
    let mut w = World::new(dep, EpisodeMode::Mission { slots }).context("invalid deployment")?;
    w.set_lambda(lambda);
    w.set_starts(Starts::Random);
    Ok(w)
}

/// Index of the training stream where the distillation's missions start (`train` flies the
/// stream from 0; a 600 000-slot run of 200-slot missions uses 3 000).
const TRAIN_OFFSET: u64 = 1_000_000;

/// Flies training missions `first..first + n` with `net` and labels every decision with the
/// rollout reference. Returns the data and how many decisions agreed.
fn collect_missions(
    dep: &Deployment,
    net: &Mlp,
    s: &DistillSettings,
    first: u64,
    n: u64,
    bar: &ProgressBar,
) -> Result<(Dataset, u64)> {
    let mut world = mission_world(dep, s.mission_slots, s.lambda)?;
    let (d, na) = (world.obs_dim(), world.n_actions());
    let l = world.n_clusters();
    let mut data = Dataset::new(d, na);
    let mut agree = 0u64;
    let mut obs = vec![0.0f32; net.n_inputs()];
    let mut flags = vec![false; na];
    let mut policy = DqnPolicy::new(net.clone());
    let mut costs = Vec::new();
    let mut row = vec![f32::NAN; na];
    for e in first..first + n {
        let seed = episode_seed(Stream::Train, s.seed, TRAIN_OFFSET + e);
        world.reset(seed);
        let mut expert = Rollout::new(Base::parse("tour", s.lambda, seed)?, s.horizon);
        expert.reset(&world, seed);
        policy.reset(&world, seed);
        loop {
            for u in 0..world.n_uavs() {
                if !world.needs_decision(u) {
                    continue;
                }
                let mask = world.mask(u);
                let a_exp: Action = mask.shield(expert.costs(&world, u, &mask, &mut costs));
                row.fill(f32::NAN);
                for &(a, c) in &costs {
                    if let Some(r) = row.get_mut(a.index(l)) {
                        *r = c as f32;
                    }
                }
                data.costs.extend_from_slice(&row);
                let a_net = mask.shield(policy.decide(&world, u, &mask));
                let k = world.observe(u, &mut obs);
                obs[k..].fill(0.0);
                flags.fill(false);
                mask.write_flags(&mut flags);
                data.obs.extend_from_slice(&obs[..d.min(obs.len())]);
                data.legal.extend_from_slice(&flags);
                data.expert.push(a_exp.index(l) as u32);
                if a_net == a_exp {
                    agree += 1;
                }
                world
                    .act_with_mask(u, a_net, &mask)
                    .map_err(|e| anyhow::anyhow!("the shielded action was refused: {e}"))?;
            }
            if world.end_slot().done {
                break;
            }
        }
        bar.inc(1);
    }
    Ok((data, agree))
}

/// [`collect_missions`] over `jobs` threads, the missions in order (the data does not depend
/// on the thread count).
fn collect(
    dep: &Deployment,
    net: &Mlp,
    s: &DistillSettings,
    first: u64,
    n: u64,
    bar: &ProgressBar,
) -> Result<(Dataset, u64)> {
    let jobs = s.jobs.clamp(1, n.max(1) as usize) as u64;
    let per = n.div_ceil(jobs);
    let parts: Vec<Result<(Dataset, u64)>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..jobs)
            .map(|j| {
                let start = first + j * per;
                let count = per.min((first + n).saturating_sub(start));
                scope.spawn(move || collect_missions(dep, net, s, start, count, bar))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a collection thread panicked")))
            })
            .collect()
    });
    let mut data = Dataset::new(0, 0);
    let mut agree = 0;
    for p in parts {
        let (d, a) = p?;
        if data.obs_dim == 0 {
            data = Dataset::new(d.obs_dim, d.n_actions);
        }
        data.append(d);
        agree += a;
    }
    Ok((data, agree))
}

/// Ergodic age, power and objective of `net` over the validation missions.
fn validate(dep: &Deployment, net: &Mlp, s: &DistillSettings) -> Result<(f64, f64, f64)> {
    let mut world = mission_world(dep, s.validation_slots, s.lambda)?;
    let mut policy = DqnPolicy::new(net.clone());
    let mut m = Metrics::default();
    for e in 0..u64::from(s.validation_missions) {
        let seed = episode_seed(Stream::Validation, s.seed, e);
        policy_core::policy::run_episode(&mut world, &mut policy, seed, &mut m);
    }
    let (age, power) = (m.ergodic_age(), m.ergodic_power_mw());
    Ok((age, power, age + f64::from(s.lambda) * power))
}

/// Adam over a flat parameter vector.
#[derive(Clone, Debug)]
struct Adam {
    t: u64,
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Adam {
    fn new(n: usize) -> Self {
        Self {
            t: 0,
            m: vec![0.0; n],
            v: vec![0.0; n],
        }
    }

    fn step(&mut self, params: &mut [f32], grads: &[f32], lr: f32) {
        let (b1, b2, eps) = (0.9f32, 0.999f32, 1e-8f32);
        // Global-norm clipping at 10, as the DQN learner.
        let norm = grads
            .iter()
            .map(|&g| f64::from(g) * f64::from(g))
            .sum::<f64>()
            .sqrt() as f32;
        let coef = (10.0 / (norm + 1e-6)).min(1.0);
        self.t += 1;
        let t = self.t as f64;
        let step = (f64::from(lr) / (1.0 - f64::from(b1).powf(t))) as f32;
        let inv_bc2 = (1.0 / (1.0 - f64::from(b2).powf(t)).sqrt()) as f32;
        for (((p, &g), m), v) in params
            .iter_mut()
            .zip(grads)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            let g = g * coef;
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= step * *m / (v.sqrt() * inv_bc2 + eps);
        }
    }
}

/// The margin loss of one row and its gradient with respect to the row's Q-values (`dq`,
/// added to, scaled by `scale`): see the module docs.
fn margin_row(
    q: &[f32],
    legal: &[bool],
    expert: usize,
    margin: f32,
    scale: f32,
    dq: &mut [f32],
) -> f32 {
    let Some(&qe) = q.get(expert) else {
        return 0.0;
    };
    let mut best = (f32::NEG_INFINITY, expert);
    for (a, (&v, &ok)) in q.iter().zip(legal).enumerate() {
        if !ok && a != expert {
            continue;
        }
        let v = if a == expert { v } else { v + margin };
        if v > best.0 {
            best = (v, a);
        }
    }
    if best.1 == expert {
        return 0.0;
    }
    if let Some(g) = dq.get_mut(best.1) {
        *g += scale;
    }
    if let Some(g) = dq.get_mut(expert) {
        *g -= scale;
    }
    best.0 - qe
}

/// The cost-fitting loss of one row (see [`Loss::Costs`]): the mean over the legal actions
/// `a` other than the expert's `e` of `(Q(a) - Q(e) + kappa (c(a) - c(e)))^2`, its gradient
/// added to `dq` scaled by `scale`.
fn cost_row(
    q: &[f32],
    costs: &[f32],
    expert: usize,
    kappa: f32,
    scale: f32,
    dq: &mut [f32],
) -> f32 {
    let (Some(&qe), Some(&ce)) = (q.get(expert), costs.get(expert)) else {
        return 0.0;
    };
    let n = costs
        .iter()
        .enumerate()
        .filter(|&(a, c)| a != expert && !c.is_nan())
        .count();
    if n == 0 || ce.is_nan() {
        return 0.0;
    }
    let w = scale / n as f32;
    let mut loss = 0.0f32;
    let mut ge = 0.0f32;
    for (a, (&qa, &ca)) in q.iter().zip(costs).enumerate() {
        if a == expert || ca.is_nan() {
            continue;
        }
        let err = qa - qe + kappa * (ca - ce);
        loss += err * err / n as f32;
        if let Some(g) = dq.get_mut(a) {
            *g += 2.0 * err * w;
        }
        ge -= 2.0 * err * w;
    }
    if let Some(g) = dq.get_mut(expert) {
        *g += ge;
    }
    loss
}

/// Scratch of [`margin_gradient`].
#[derive(Debug, Default)]
struct Scratch {
    ws: Workspace,
    x: Vec<f32>,
    dq: Vec<f32>,
    deltas: Vec<Vec<f32>>,
    grads: Vec<f32>,
}

/// The mean margin loss of the rows `rows` of `data` and its gradient with respect to every
/// parameter of `net` (in `sc.grads`).
fn margin_gradient(
    net: &Mlp,
    data: &Dataset,
    rows: &[usize],
    s: &DistillSettings,
    sc: &mut Scratch,
) -> f32 {
    let (d, na, b) = (data.obs_dim, data.n_actions, rows.len());
    sc.x.clear();
    for &r in rows {
        sc.x.extend_from_slice(&data.obs[r * d..(r + 1) * d]);
    }
    let q = net.forward(&sc.x, b, &mut sc.ws).to_vec();
    sc.dq.clear();
    sc.dq.resize(b * na, 0.0);
    let scale = 1.0 / b as f32;
    let mut loss = 0.0f32;
    for (i, &r) in rows.iter().enumerate() {
        let (q, dq) = (&q[i * na..(i + 1) * na], &mut sc.dq[i * na..(i + 1) * na]);
        let expert = data.expert[r] as usize;
        loss += match s.loss {
            Loss::Margin => margin_row(
                q,
                &data.legal[r * na..(r + 1) * na],
                expert,
                s.margin,
                scale,
                dq,
            ),
            Loss::Costs => cost_row(
                q,
                &data.costs[r * na..(r + 1) * na],
                expert,
                s.cost_scale,
                scale,
                dq,
            ),
        };
    }
    // Backward: delta of the top layer is dq (no activation on the output).
    let dims = net.dims().to_vec();
    let n_layers = net.n_layers();
    sc.grads.clear();
    sc.grads.resize(net.params().len(), 0.0);
    sc.deltas.resize_with(n_layers, Vec::new);
    sc.deltas[n_layers - 1].clear();
    sc.deltas[n_layers - 1].extend_from_slice(&sc.dq);
    for l in (0..n_layers).rev() {
        let (n_in, n_out) = (dims[l], dims[l + 1]);
        let off = net.offset(l);
        let (gw, gb) = sc.grads[off..off + n_in * n_out + n_out].split_at_mut(n_in * n_out);
        let (lower, upper) = sc.deltas.split_at_mut(l);
        let delta = &upper[0][..b * n_out];
        let input: &[f32] = if l == 0 {
            &sc.x[..b * n_in]
        } else {
            &sc.ws.acts[l - 1][..b * n_in]
        };
        matmul(n_in, n_out, b, gw, false, input, true, delta, false);
        gb.fill(0.0);
        for row in delta.chunks_exact(n_out) {
            gb.iter_mut().zip(row).for_each(|(g, &v)| *g += v);
        }
        if l > 0 {
            let prev = &mut lower[l - 1];
            prev.clear();
            prev.resize(b * n_in, 0.0);
            let (w, _) = net.layer(l);
            matmul(b, n_in, n_out, prev, false, delta, false, w, true);
            prev.iter_mut().zip(input).for_each(|(g, &h)| {
                if h <= 0.0 {
                    *g = 0.0
                }
            });
        }
    }
    loss * scale
}

/// `epochs` passes of minibatch Adam over `data`; returns the last pass's mean loss.
fn fine_tune(
    net: &mut Mlp,
    data: &Dataset,
    s: &DistillSettings,
    adam: &mut Adam,
    rng: &mut Pcg32,
) -> f64 {
    let n = data.len();
    let mut order: Vec<usize> = (0..n).collect();
    let mut sc = Scratch::default();
    let mut last = 0.0f64;
    for _ in 0..s.epochs {
        // Fisher-Yates with the run's stream.
        for i in (1..n).rev() {
            let j = rng.below((i + 1) as u32) as usize;
            order.swap(i, j);
        }
        let (mut sum, mut batches) = (0.0f64, 0u64);
        for rows in order.chunks(s.batch_size) {
            let loss = margin_gradient(net, data, rows, s, &mut sc);
            adam.step(net.params_mut(), &sc.grads, s.learning_rate);
            sum += f64::from(loss);
            batches += 1;
        }
        last = sum / batches.max(1) as f64;
    }
    last
}

/// Distils the rollout reference into `net` (see the module docs); returns the kept network
/// and the report. `log` gets one line per round.
pub fn distill(
    dep: &Deployment,
    net: Mlp,
    s: &DistillSettings,
    quiet: bool,
    log: &mut dyn FnMut(&str),
) -> Result<(Mlp, DistillReport)> {
    s.validate()?;
    let world = mission_world(dep, s.mission_slots, s.lambda)?;
    if net.n_inputs() != world.obs_dim() || net.n_outputs() != world.n_actions() {
        bail!(
            "network {:?} does not fit observation {} / actions {}",
            net.dims(),
            world.obs_dim(),
            world.n_actions()
        );
    }
    let t0 = Instant::now();
    let (age, power_mw, objective) = validate(dep, &net, s)?;
    let mut rounds = vec![Round {
        round: 0,
        samples: 0,
        agreement_before: None,
        loss: None,
        age,
        power_mw,
        objective,
        wall_s: t0.elapsed().as_secs_f64(),
    }];
    log(&format!(
        "round 0 (as given): validation age {age:.3}, power {power_mw:.4} mW, objective {objective:.4}"
    ));
    let mut best = (objective, 0u32, net.clone());
    let mut net = net;
    let mut data = Dataset::new(world.obs_dim(), world.n_actions());
    let mut adam = Adam::new(net.params().len());
    let mut rng = Pcg32::new(s.seed ^ 0xD157_1111);
    for r in 1..=s.rounds {
        let t = Instant::now();
        let bar = if quiet {
            ProgressBar::hidden()
        } else {
            ProgressBar::new(u64::from(s.missions_per_round))
        };
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix:>8} [{bar:30}] {pos}/{len} missions labelled by the rollout {elapsed_precise} eta {eta}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        bar.set_prefix(format!("round {r}"));
        let first = u64::from(r - 1) * u64::from(s.missions_per_round);
        let (new, agree) = collect(dep, &net, s, first, u64::from(s.missions_per_round), &bar)?;
        bar.finish_and_clear();
        let visited = new.len();
        data.append(new);
        let loss = fine_tune(&mut net, &data, s, &mut adam, &mut rng);
        let (age, power_mw, objective) = validate(dep, &net, s)?;
        let agreement = agree as f64 / visited.max(1) as f64;
        log(&format!(
            "round {r}: {visited} states (network agreed with the rollout on {:.1} %), {} in all, loss {loss:.4}; validation age {age:.3}, power {power_mw:.4} mW, objective {objective:.4}",
            100.0 * agreement,
            data.len()
        ));
        rounds.push(Round {
            round: r,
            samples: data.len(),
            agreement_before: Some(agreement),
            loss: Some(loss),
            age,
            power_mw,
            objective,
            wall_s: t.elapsed().as_secs_f64(),
        });
        if objective < best.0 {
            best = (objective, r, net.clone());
        }
    }
    let report = DistillReport {
        settings: s.clone(),
        rounds,
        kept: best.1,
    };
    Ok((best.2, report))
}

/// Writes `net` as an f32 model blob for `dep` at `out` (what `export --checkpoint` reads).
pub fn write_network(net: &Mlp, dep: &Deployment, out: &Path) -> Result<()> {
    let blob = crate::quant::write_f32_blob(&dep.fingerprint(), &net.to_layers())
        .map_err(|e| anyhow::anyhow!("writing the f32 blob: {e}"))?;
    host_common::fsio::write_atomic(out, &blob)
        .with_context(|| format!("cannot write {}", out.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn margin_row_is_zero_when_the_expert_leads_by_the_margin() {
        let q = [1.0, 2.0, 0.5];
        let legal = [true, true, true];
        let mut dq = [0.0; 3];
        assert_eq!(margin_row(&q, &legal, 1, 0.5, 1.0, &mut dq), 0.0);
        assert_eq!(dq, [0.0; 3]);
        // Not by the margin: the runner-up is pushed down, the expert up.
        let loss = margin_row(&q, &legal, 1, 1.5, 1.0, &mut dq);
        assert!((loss - 0.5).abs() < 1e-6);
        assert_eq!(dq, [1.0, -1.0, 0.0]);
        // An illegal action never counts, however large.
        let mut dq = [0.0; 3];
        assert_eq!(
            margin_row(&[9.0, 2.0, 0.5], &[false, true, true], 1, 0.5, 1.0, &mut dq),
            0.0
        );
    }

    /// The backward pass agrees with finite differences of the loss.
    #[test]
    fn margin_gradient_matches_finite_differences() {
        let dims = [5usize, 7, 6, 4];
        let mut rng = crate::dqn::rng::Rng::new(3, 0);
        let net = Mlp::init_he(&dims, &mut rng).expect("net");
        let mut data = Dataset::new(5, 4);
        let mut p = Pcg32::new(9);
        for i in 0..6 {
            for _ in 0..5 {
                data.obs.push(p.next_u32() as f32 / u32::MAX as f32 - 0.3);
            }
            for a in 0..4 {
                data.legal.push(a != i % 4 || a == (i + 1) % 4);
            }
            data.expert.push(((i + 1) % 4) as u32);
        }
        let rows: Vec<usize> = (0..6).collect();
        for i in 0..6 * 4 {
            data.costs.push(if data.legal[i] {
                (i * 7 % 5) as f32
            } else {
                f32::NAN
            });
        }
        for loss in [Loss::Margin, Loss::Costs] {
            // A large margin: every row has a violation, so the loss is smooth here.
            let s = DistillSettings {
                margin: 5.0,
                loss,
                cost_scale: 0.3,
                ..DistillSettings::default()
            };
            let mut sc = Scratch::default();
            margin_gradient(&net, &data, &rows, &s, &mut sc);
            let grads = sc.grads.clone();
            let h = 1e-3f32;
            for k in (0..net.params().len()).step_by(7) {
                let mut plus = net.clone();
                plus.params_mut()[k] += h;
                let mut minus = net.clone();
                minus.params_mut()[k] -= h;
                let lp = margin_gradient(&plus, &data, &rows, &s, &mut Scratch::default());
                let lm = margin_gradient(&minus, &data, &rows, &s, &mut Scratch::default());
                let fd = (lp - lm) / (2.0 * h);
                assert!(
                    (fd - grads[k]).abs() < 2e-2 * (1.0 + fd.abs()),
                    "{loss:?}, parameter {k}: finite difference {fd}, backward {}",
                    grads[k]
                );
            }
        }
    }
}
