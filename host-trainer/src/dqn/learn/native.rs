//! The native learner: forward, backward, global-norm clipping and Adam written out in `f32`
//! over [`Mlp`]'s flat parameters, with the matrix products on `gemm`.
//!
//! It computes what the burn engine computes with autodiff (`learn::cross_engine` compares
//! the two after identical steps) in a fraction of the time: no graph, no
//! allocation per step, one forward of `2B` rows for `s` and `s'` through the online net.

use serde::{Deserialize, Serialize};

use super::super::config::QHead;
use super::super::linalg::matmul;
use super::super::mlp::{Mlp, Workspace};
use super::super::replay::Batch;
use super::target::{huber, td_targets};
use super::StepParams;

/// Adam moments over the flat parameter vector, and the step count (PyTorch's `state_steps`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamState {
    /// Steps taken.
    pub t: u64,
    /// First moments.
    pub m: Vec<f32>,
    /// Second moments.
    pub v: Vec<f32>,
}

/// Online and target network, Adam state and scratch buffers.
#[derive(Clone, Debug)]
pub struct NativeLearner {
    online: Mlp,
    target: Mlp,
    adam: AdamState,
    p: StepParams,
    grads: Vec<f32>,
    ws_online: Workspace,
    ws_target: Workspace,
    deltas: Vec<Vec<f32>>,
    dq: Vec<f32>,
    y: Vec<f32>,
    /// The output layer's own parameters when the head is not plain.
    head: Option<HeadParams>,
}

/// The output layer of a dueling or factored head ([`QHead`]) in its own parameters: raw
/// rows `r` of `n_in` weights and a bias each, and for every action the raw rows whose sum is
/// its output row. Adam runs on the raw rows; after each step they fold into the online
/// network's plain output layer, which acts, feeds the target network, and is what the
/// exporter and the flight controller see. The fold of the initial raw rows is the initial
/// output layer, so a head changes how the layer learns, never the network it starts from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HeadParams {
    kind: QHead,
    n_in: usize,
    n_actions: usize,
    /// Raw rows per action.
    per_action: usize,
    /// `rows[a * per_action..][..per_action]`: the raw rows of action `a`.
    rows: Vec<u32>,
    n_raw: usize,
    /// Raw weights, `[n_in][n_raw]` as the network's layers are laid out.
    w: Vec<f32>,
    /// Raw biases.
    b: Vec<f32>,
    /// Adam moments over `w` then `b` (the step count is the network's).
    m: Vec<f32>,
    v: Vec<f32>,
    #[serde(skip)]
    grad: Vec<f32>,
}

impl HeadParams {
    /// The head `kind` for `online`'s output layer (`None` for the plain head). A factored
    /// head needs `5 (L + 1)` actions, as the shield's action index has.
    pub fn new(kind: QHead, online: &Mlp) -> Result<Option<Self>, String> {
        let top = online.n_layers() - 1;
        let (n_in, na) = (online.dims()[top], online.n_outputs());
        let moves = policy_core::shield::Move::ALL.len();
        let (per_action, n_raw, rows): (usize, usize, Vec<u32>) = match kind {
            QHead::Plain => return Ok(None),
            // V, then one row per action.
            QHead::Dueling => (2, 1 + na, (0..na).flat_map(|a| [0, 1 + a as u32]).collect()),
            // V, a row per move, per schedule, then per action.
            QHead::Factored => {
                if na % moves != 0 {
                    return Err(format!(
                        "a factored head needs a multiple of {moves} actions (moves x schedules), not {na}"
                    ));
                }
                let per = na / moves;
                let (m0, s0, a0) = (1, 1 + moves, 1 + moves + per);
                (
                    4,
                    a0 + na,
                    (0..na)
                        .flat_map(|a| [0, m0 + a / per, s0 + a % per, a0 + a].map(|r| r as u32))
                        .collect(),
                )
            }
        };
        let (wq, bq) = online.layer(top);
        let own = n_raw - na;
        let mut w = vec![0.0; n_in * n_raw];
        let mut b = vec![0.0; n_raw];
        for k in 0..n_in {
            w[k * n_raw + own..(k + 1) * n_raw].copy_from_slice(&wq[k * na..(k + 1) * na]);
        }
        b[own..].copy_from_slice(bq);
        let n = w.len() + b.len();
        Ok(Some(Self {
            kind,
            n_in,
            n_actions: na,
            per_action,
            rows,
            n_raw,
            w,
            b,
            m: vec![0.0; n],
            v: vec![0.0; n],
            grad: vec![0.0; n],
        }))
    }

    /// Which head.
    pub fn kind(&self) -> QHead {
        self.kind
    }

    /// Whether every parameter and moment is finite.
    pub fn is_finite(&self) -> bool {
        [&self.w, &self.b, &self.m, &self.v]
            .iter()
            .all(|v| v.iter().all(|x| x.is_finite()))
    }

    fn fits(&self, online: &Mlp) -> bool {
        let top = online.n_layers() - 1;
        let n = self.n_in * self.n_raw + self.n_raw;
        online.dims()[top] == self.n_in
            && online.n_outputs() == self.n_actions
            && self.rows.len() == self.n_actions * self.per_action
            && self.rows.iter().all(|&r| (r as usize) < self.n_raw)
            && self.w.len() + self.b.len() == n
            && self.m.len() == n
            && self.v.len() == n
    }

    /// Writes the plain output layer these raw rows stand for into `online`.
    pub fn fold(&self, online: &mut Mlp) {
        let top = online.n_layers() - 1;
        let off = online.offset(top);
        let (na, n_raw, k_rows) = (self.n_actions, self.n_raw, self.per_action);
        let (wq, bq) =
            online.params_mut()[off..off + self.n_in * na + na].split_at_mut(self.n_in * na);
        for (a, rows) in self.rows.chunks_exact(k_rows).enumerate() {
            for k in 0..self.n_in {
                let raw = &self.w[k * n_raw..(k + 1) * n_raw];
                wq[k * na + a] = rows.iter().map(|&r| raw[r as usize]).sum();
            }
            bq[a] = rows.iter().map(|&r| self.b[r as usize]).sum();
        }
    }

    /// Adds one sample's output gradient `g` at action `a` with input `h` to the raw gradient.
    #[inline(always)]
    fn accumulate(&mut self, a: usize, g: f32, h: &[f32]) {
        let n_raw = self.n_raw;
        let (gw, gb) = self.grad.split_at_mut(self.n_in * n_raw);
        for &r in &self.rows[a * self.per_action..(a + 1) * self.per_action] {
            let r = r as usize;
            gb[r] += g;
            for (k, &hk) in h.iter().enumerate() {
                gw[k * n_raw + r] += g * hk;
            }
        }
    }
}

/// Milliseconds spent in the parts of the last learn steps (accumulated; for the benchmark).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepTimes {
    /// Online (s and s') and target (s') forward passes and the TD targets.
    pub forward: f64,
    /// Loss gradient and backpropagation.
    pub backward: f64,
    /// Clipping and Adam.
    pub update: f64,
}

impl NativeLearner {
    /// A learner starting from `online`, with the target a copy of it and fresh Adam state.
    pub fn new(online: Mlp, p: StepParams) -> Self {
        let target = online.clone();
        let adam = AdamState {
            t: 0,
            m: vec![0.0; online.params().len()],
            v: vec![0.0; online.params().len()],
        };
        Self::from_parts(online, target, adam, p)
    }

    /// A learner from saved parts. `target` must have `online`'s shape and `adam` its size.
    pub fn from_parts(online: Mlp, target: Mlp, adam: AdamState, p: StepParams) -> Self {
        assert_eq!(online.dims(), target.dims());
        assert_eq!(adam.m.len(), online.params().len());
        assert_eq!(adam.v.len(), online.params().len());
        let n_layers = online.n_layers();
        Self {
            grads: vec![0.0; online.params().len()],
            online,
            target,
            adam,
            p,
            ws_online: Workspace::default(),
            ws_target: Workspace::default(),
            deltas: vec![Vec::new(); n_layers],
            dq: Vec::new(),
            y: Vec::new(),
            head: None,
        }
    }

    /// [`new`](Self::new) with the head `p.head` on `online`'s output layer.
    pub fn with_head(online: Mlp, p: StepParams) -> Result<Self, String> {
        let head = HeadParams::new(p.head, &online)?;
        let mut l = Self::new(online, p);
        l.head = head;
        Ok(l)
    }

    /// Continues with a saved head, whose fold the online network must already hold.
    pub fn set_head(&mut self, head: HeadParams) -> Result<(), String> {
        if !head.fits(&self.online) {
            return Err("the saved output head does not match the network".into());
        }
        let mut folded = self.online.clone();
        head.fold(&mut folded);
        let top = self.online.n_layers() - 1;
        let (a, b) = (folded.layer(top), self.online.layer(top));
        let close = |x: &[f32], y: &[f32]| {
            x.iter()
                .zip(y)
                .all(|(p, q)| (p - q).abs() <= 1e-5 * (1.0 + q.abs()))
        };
        if !(close(a.0, b.0) && close(a.1, b.1)) {
            return Err("the saved output head is not the network's output layer".into());
        }
        let n = head.w.len() + head.b.len();
        self.head = Some(HeadParams {
            grad: vec![0.0; n],
            ..head
        });
        Ok(())
    }

    /// The output head's own parameters, when it is not plain.
    pub fn head(&self) -> Option<&HeadParams> {
        self.head.as_ref()
    }

    /// The online network.
    pub fn online(&self) -> &Mlp {
        &self.online
    }

    /// The target network.
    pub fn target(&self) -> &Mlp {
        &self.target
    }

    /// The Adam state.
    pub fn adam(&self) -> &AdamState {
        &self.adam
    }

    /// Gradient of the last learn step (before clipping), in the flat parameter layout.
    pub fn last_gradient(&self) -> &[f32] {
        &self.grads
    }

    /// `target = tau * online + (1 - tau) * target`; `tau = 1` copies.
    pub fn update_target(&mut self, tau: f32) {
        if tau >= 1.0 {
            self.target
                .params_mut()
                .copy_from_slice(self.online.params());
            return;
        }
        for (t, &o) in self
            .target
            .params_mut()
            .iter_mut()
            .zip(self.online.params())
        {
            *t = tau * o + (1.0 - tau) * *t;
        }
    }

    /// One learn step on `batch`; returns the mean Huber loss before the update.
    pub fn learn(&mut self, batch: &Batch) -> f32 {
        self.learn_timed(batch, None)
    }

    /// [`learn`](Self::learn), adding the time of its parts to `times`.
    pub fn learn_timed(&mut self, batch: &Batch, times: Option<&mut StepTimes>) -> f32 {
        // The whole step is compiled for the best instruction set the CPU has (pulp's safe
        // run-time dispatch), so the elementwise loops (bias, ReLU, Adam) vectorise with AVX-512
        // or AVX2 rather than the SSE2 baseline. No loop here reorders a sum, so the result does
        // not depend on the instruction set picked; the gemm kernels do their own dispatch.
        struct Step<'a> {
            learner: &'a mut NativeLearner,
            batch: &'a Batch,
            times: Option<&'a mut StepTimes>,
        }
        impl pulp::WithSimd for Step<'_> {
            type Output = f32;
            // Inlined (with `learn_impl`) into pulp's `#[target_feature]` function; a closure
            // would not be, and would stay at the baseline instruction set.
            #[inline(always)]
            fn with_simd<S: pulp::Simd>(self, _simd: S) -> f32 {
                self.learner.learn_impl(self.batch, self.times)
            }
        }
        pulp::Arch::new().dispatch(Step {
            learner: self,
            batch,
            times,
        })
    }

    /// Global-norm clipping (PyTorch `clip_grad_norm_`), then Adam (PyTorch's formula). The
    /// clip factor is applied inside the Adam loop; the stored gradient stays unclipped.
    #[inline(always)]
    fn clip_and_adam(&mut self) {
        let mut coef = 1.0f32;
        if let Some(max_norm) = self.p.max_grad_norm {
            let head = self.head.as_ref().map_or(0.0, |h| sum_squares(&h.grad));
            let norm = (sum_squares(&self.grads) + head).sqrt() as f32;
            coef = (max_norm / (norm + 1e-6)).min(1.0);
        }
        self.adam.t += 1;
        let t = self.adam.t as f64;
        let bc1 = 1.0 - (self.p.beta1 as f64).powf(t);
        let bc2_sqrt = (1.0 - (self.p.beta2 as f64).powf(t)).sqrt();
        let step = (self.p.lr as f64 / bc1) as f32;
        let inv_bc2_sqrt = (1.0 / bc2_sqrt) as f32;
        let (b1, b2, eps) = (self.p.beta1, self.p.beta2, self.p.eps);
        let adam = |params: &mut [f32], grads: &[f32], ms: &mut [f32], vs: &mut [f32]| {
            for (((p, &g), m), v) in params.iter_mut().zip(grads).zip(ms).zip(vs) {
                let g = g * coef;
                *m = flush(b1 * *m + (1.0 - b1) * g);
                *v = flush(b2 * *v + (1.0 - b2) * g * g);
                *p -= step * *m / (v.sqrt() * inv_bc2_sqrt + eps);
            }
        };
        adam(
            self.online.params_mut(),
            &self.grads,
            &mut self.adam.m,
            &mut self.adam.v,
        );
        if let Some(h) = &mut self.head {
            let nw = h.w.len();
            let (gw, gb) = h.grad.split_at(nw);
            let (mw, mb) = h.m.split_at_mut(nw);
            let (vw, vb) = h.v.split_at_mut(nw);
            adam(&mut h.w, gw, mw, vw);
            adam(&mut h.b, gb, mb, vb);
            h.fold(&mut self.online);
        }
    }

    #[inline(always)]
    fn learn_impl(&mut self, batch: &Batch, times: Option<&mut StepTimes>) -> f32 {
        let clock = std::time::Instant::now();
        let (b, d, na) = (batch.size, batch.obs_dim, batch.n_actions);
        let n_layers = self.online.n_layers();
        let dims = self.online.dims();

        // Forward: online over [s; s'] in one pass (s' only needed for the Double-DQN argmax),
        // target over s'.
        let rows = if self.p.double_dqn { 2 * b } else { b };
        self.online
            .forward(&batch.states, rows, &mut self.ws_online);
        let q_target_next = self
            .target
            .forward(&batch.states[b * d..], b, &mut self.ws_target);
        let q_online = &self.ws_online.acts[n_layers - 1];
        let q_select = if self.p.double_dqn {
            &q_online[b * na..2 * b * na]
        } else {
            q_target_next
        };
        self.y.resize(b, 0.0);
        td_targets(q_select, q_target_next, batch, &mut self.y);
        let t_forward = clock.elapsed();

        // Loss and its gradient with respect to Q(s, .): one non-zero per row, kept as
        // `dq[i]` at column `actions[i]`.
        for (l, delta) in self.deltas.iter_mut().enumerate() {
            delta.resize(b * dims[l + 1], 0.0);
        }
        let mut loss = 0.0f64;
        let dq = &mut self.dq;
        dq.resize(b, 0.0);
        for i in 0..b {
            let a = batch.actions[i] as usize;
            let diff = q_online[i * na + a] - self.y[i];
            loss += huber(diff, self.p.huber_delta) as f64;
            dq[i] = diff.clamp(-self.p.huber_delta, self.p.huber_delta) / b as f32;
        }

        // Backward through the cached activations of the first b rows. Output layer: the
        // gradient is one-hot per row, so dW and the delta below are row scatters and gathers
        // instead of two products.
        let top = n_layers - 1;
        {
            let (n_in, n_out) = (dims[top], dims[top + 1]);
            let off = self.online.offset(top);
            let (gw, gb) = self.grads[off..off + n_in * n_out + n_out].split_at_mut(n_in * n_out);
            let input: &[f32] = if top == 0 {
                &batch.states[..b * n_in]
            } else {
                &self.ws_online.acts[top - 1][..b * n_in]
            };
            let (w, _) = self.online.layer(top);
            gw.fill(0.0);
            gb.fill(0.0);
            if let Some(head) = &mut self.head {
                // The output layer learns in the head's rows; its plain gradient stays zero.
                head.grad.fill(0.0);
            }
            for i in 0..b {
                let (a, g) = (batch.actions[i] as usize, dq[i]);
                let h = &input[i * n_in..(i + 1) * n_in];
                match &mut self.head {
                    None => {
                        gb[a] += g;
                        for (k, &hk) in h.iter().enumerate() {
                            gw[k * n_out + a] += g * hk;
                        }
                    }
                    Some(head) => head.accumulate(a, g, h),
                }
                if top > 0 {
                    // delta_{top-1}[i] = g * W[:, a] * relu'(h).
                    let prev = &mut self.deltas[top - 1][i * n_in..(i + 1) * n_in];
                    for (k, (p, &hk)) in prev.iter_mut().zip(h).enumerate() {
                        *p = if hk > 0.0 { g * w[k * n_out + a] } else { 0.0 };
                    }
                }
            }
        }
        // Hidden layers.
        for l in (0..top).rev() {
            let (n_in, n_out) = (dims[l], dims[l + 1]);
            let off = self.online.offset(l);
            let (gw, gb) = self.grads[off..off + n_in * n_out + n_out].split_at_mut(n_in * n_out);
            let (lower, upper) = self.deltas.split_at_mut(l);
            let delta = &upper[0][..b * n_out];
            let input: &[f32] = if l == 0 {
                &batch.states[..b * n_in]
            } else {
                &self.ws_online.acts[l - 1][..b * n_in]
            };
            // dW = input^T delta, db = column sums of delta.
            matmul(n_in, n_out, b, gw, false, input, true, delta, false);
            gb.fill(0.0);
            for row in delta.chunks_exact(n_out) {
                gb.iter_mut().zip(row).for_each(|(g, &v)| *g += v);
            }
            if l > 0 {
                // delta_{l-1} = (delta W^T) * relu'(h_{l-1}).
                let prev = &mut lower[l - 1][..b * n_in];
                let (w, _) = self.online.layer(l);
                matmul(b, n_in, n_out, prev, false, delta, false, w, true);
                prev.iter_mut().zip(input).for_each(|(g, &h)| {
                    if h <= 0.0 {
                        *g = 0.0
                    }
                });
            }
        }
        let t_backward = clock.elapsed();

        self.clip_and_adam();
        if let Some(times) = times {
            let t_all = clock.elapsed();
            times.forward += t_forward.as_secs_f64() * 1e3;
            times.backward += (t_backward - t_forward).as_secs_f64() * 1e3;
            times.update += (t_all - t_backward).as_secs_f64() * 1e3;
        }
        (loss / b as f64) as f32
    }
}

/// Moments of parameters whose gradient stays zero (dead ReLUs, unused actions) decay
/// geometrically into the subnormal range, where x86 arithmetic is ~100x slower; below 1e-30
/// they are set to zero. This changes no update: `m < 1e-30` moves a weight by less than
/// `lr * 1e-22`, and `sqrt(v) < 1e-15` is far below `eps`.
#[inline(always)]
fn flush(x: f32) -> f32 {
    if x.abs() < 1e-30 {
        0.0
    } else {
        x
    }
}

/// Sum of squares with 16 independent lanes (vectorises; fixed order, so reproducible).
fn sum_squares(x: &[f32]) -> f64 {
    let mut lanes = [0.0f32; 16];
    let chunks = x.chunks_exact(16);
    let tail = chunks.remainder();
    for c in chunks {
        for (l, &v) in lanes.iter_mut().zip(c) {
            *l += v * v;
        }
    }
    lanes.iter().map(|&l| l as f64).sum::<f64>() + tail.iter().map(|&v| (v * v) as f64).sum::<f64>()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::dqn::rng::Rng;

    /// A random batch with legal masks (at least one action legal per row) and some terminals.
    pub(crate) fn random_batch(rng: &mut Rng, b: usize, d: usize, na: usize) -> Batch {
        let mut batch = Batch::new(b, d, na);
        batch.states.iter_mut().for_each(|x| *x = rng.unit_f32());
        let w = batch.mask_words();
        for i in 0..b {
            batch.actions[i] = rng.below(na) as u32;
            batch.rewards[i] = rng.uniform(-30.0, -1.0);
            batch.discounts[i] = if rng.below(5) == 0 { 0.0 } else { 0.99 };
            for a in 0..na {
                if rng.below(3) > 0 || a == i % na {
                    batch.next_legal[i * w + a / 64] |= 1 << (a % 64);
                }
            }
        }
        batch
    }

    pub(crate) fn params(max_grad_norm: Option<f32>, double_dqn: bool) -> StepParams {
        StepParams {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            huber_delta: 1.0,
            max_grad_norm,
            double_dqn,
            head: QHead::Plain,
        }
    }

    /// The learn step's mean Huber loss of `net` on `batch` (Double DQN), the target network
    /// held at `target`: what finite differences of the gradient are taken of.
    fn batch_loss(net: &Mlp, target: &Mlp, batch: &Batch) -> f64 {
        let (b, d, na) = (batch.size, batch.obs_dim, batch.n_actions);
        let mut ws = Workspace::default();
        let q_online_next = net.forward(&batch.states[b * d..], b, &mut ws).to_vec();
        let q_target_next = target
            .forward(&batch.states[b * d..], b, &mut Workspace::default())
            .to_vec();
        let mut y = vec![0.0; b];
        td_targets(&q_online_next, &q_target_next, batch, &mut y);
        let q = net.forward(&batch.states[..b * d], b, &mut ws).to_vec();
        (0..b)
            .map(|i| huber(q[i * na + batch.actions[i] as usize] - y[i], 1.0) as f64)
            .sum::<f64>()
            / b as f64
    }

    #[test]
    fn gradient_matches_finite_differences() {
        // Plain SGD view: with lr tiny the Adam step is irrelevant; compare the stored
        // gradient with central differences of the loss.
        let mut rng = Rng::new(8, 0);
        let dims = [4, 6, 3];
        let init = Mlp::init(&dims, &mut rng).unwrap();
        let batch = random_batch(&mut rng, 8, 4, 3);
        let p = params(None, true);
        let loss_at = |net: &Mlp| batch_loss(net, &init, &batch);
        let mut learner = NativeLearner::new(init.clone(), p);
        learner.learn(&batch);
        let grad = learner.last_gradient().to_vec();
        // The argmax in the target is piecewise constant, so finite differences see only the
        // gradient through Q(s, a), as the analytic one does.
        for k in (0..init.params().len()).step_by(5) {
            let h = 1e-3;
            let mut plus = init.clone();
            plus.params_mut()[k] += h;
            let mut minus = init.clone();
            minus.params_mut()[k] -= h;
            let fd = (loss_at(&plus) - loss_at(&minus)) / (2.0 * h as f64);
            assert!(
                (fd as f32 - grad[k]).abs() < 2e-3,
                "param {k}: fd {fd} vs {}",
                grad[k]
            );
        }
    }

    fn with(head: QHead) -> StepParams {
        StepParams {
            head,
            ..params(None, true)
        }
    }

    #[test]
    fn a_head_starts_from_the_plain_output_layer_and_folds_back_into_it() {
        let mut rng = Rng::new(3, 0);
        let init = Mlp::init(&[6, 9, 15], &mut rng).unwrap();
        for kind in [QHead::Dueling, QHead::Factored] {
            let l = NativeLearner::with_head(init.clone(), with(kind)).unwrap();
            let h = l.head().expect("a head");
            let mut folded = init.clone();
            folded.params_mut().fill(0.0);
            h.fold(&mut folded);
            assert_eq!(folded.layer(1), init.layer(1), "{kind:?}");
        }
        assert!(NativeLearner::with_head(init.clone(), with(QHead::Plain))
            .unwrap()
            .head()
            .is_none());
        // 15 actions are 5 moves x 3 schedules; 14 are not.
        let odd = Mlp::init(&[6, 9, 14], &mut rng).unwrap();
        let e = NativeLearner::with_head(odd, with(QHead::Factored)).unwrap_err();
        assert!(e.contains("multiple of 5"), "{e}");
    }

    /// One learn step on a batch that takes only action `a`, through a network without hidden
    /// layers (the output layer is the whole network): how much each action's output row moved.
    fn moved_rows(kind: QHead, a: usize) -> Vec<f32> {
        let mut rng = Rng::new(4, 0);
        let (d, na) = (5, 15);
        let init = Mlp::init(&[d, na], &mut rng).unwrap();
        let mut batch = random_batch(&mut rng, 16, d, na);
        batch.actions.iter_mut().for_each(|x| *x = a as u32);
        let mut l = NativeLearner::with_head(init.clone(), with(kind)).unwrap();
        l.learn(&batch);
        let (w0, b0) = init.layer(0);
        let (w1, b1) = l.online().layer(0);
        (0..na)
            .map(|j| {
                let dw: f32 = (0..d)
                    .map(|k| (w1[k * na + j] - w0[k * na + j]).abs())
                    .sum();
                dw + (b1[j] - b0[j]).abs()
            })
            .collect()
    }

    #[test]
    fn heads_spread_one_action_s_update_as_they_say() {
        // Action 7 = move 2, schedule 1 (3 per move).
        let plain = moved_rows(QHead::Plain, 7);
        assert!(plain[7] > 0.0);
        assert!(plain.iter().enumerate().all(|(j, &x)| j == 7 || x == 0.0));
        // Dueling: the value row moves every action, the taken one most.
        let duel = moved_rows(QHead::Dueling, 7);
        assert!(duel.iter().all(|&x| x > 0.0));
        assert!(duel.iter().enumerate().all(|(j, &x)| j == 7 || x < duel[7]));
        // Factored: the same move (6, 8) or schedule (1, 4, 10, 13) moves more than neither.
        let f = moved_rows(QHead::Factored, 7);
        let (same_move, same_sched, neither) = (f[6], f[4], f[0]);
        assert!(f[7] > same_move && f[7] > same_sched);
        assert!(same_move > neither && same_sched > neither && neither > 0.0);
        assert!((f[6] - f[8]).abs() < 1e-6 && (f[1] - f[13]).abs() < 1e-6);
    }

    #[test]
    fn head_gradient_matches_finite_differences() {
        // The raw rows' gradient against central differences of the loss through the fold.
        let mut rng = Rng::new(9, 0);
        let dims = [4, 6, 10];
        let init = Mlp::init(&dims, &mut rng).unwrap();
        let batch = random_batch(&mut rng, 8, 4, 10);
        let loss_at = |net: &Mlp| batch_loss(net, &init, &batch);
        for kind in [QHead::Dueling, QHead::Factored] {
            let mut l = NativeLearner::with_head(init.clone(), with(kind)).unwrap();
            let head0 = l.head().unwrap().clone();
            l.learn(&batch);
            let grad = l.head().unwrap().grad.clone();
            let nw = head0.w.len();
            for k in (0..grad.len()).step_by(3) {
                let at = |delta: f32| {
                    let mut h = head0.clone();
                    if k < nw {
                        h.w[k] += delta;
                    } else {
                        h.b[k - nw] += delta;
                    }
                    let mut net = init.clone();
                    h.fold(&mut net);
                    loss_at(&net)
                };
                let fd = (at(1e-3) - at(-1e-3)) / 2e-3;
                assert!(
                    (fd as f32 - grad[k]).abs() < 2e-3,
                    "{kind:?} raw {k}: fd {fd} vs {}",
                    grad[k]
                );
            }
        }
    }
}
