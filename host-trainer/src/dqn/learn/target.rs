//! What both engines share: the TD target of a replay batch and the Huber loss.

use policy_core::nn::masked_argmax_f32;

use super::super::mlp::bit;
use super::super::replay::Batch;

/// TD targets `y_i = r_i + discount_i * Q_target(s'_i, a*_i)` with
/// `a*_i = argmax over legal a of q_select(s'_i, a)`.
///
/// `q_select` is the online net's `Q(s', .)` for Double DQN, the target net's for vanilla DQN;
/// both `[size][n_actions]`. Illegal actions never win the argmax, whatever their value. Rows
/// with `discount = 0` (terminal) do not bootstrap; a non-terminal row without any legal action
/// (which the environment contract rules out) does not bootstrap either.
pub fn td_targets(q_select: &[f32], q_target: &[f32], batch: &Batch, out: &mut [f32]) {
    let na = batch.n_actions;
    for i in 0..batch.size {
        let disc = batch.discounts[i];
        out[i] = batch.rewards[i];
        if disc == 0.0 {
            continue;
        }
        let legal = batch.legal(i);
        let row = &q_select[i * na..(i + 1) * na];
        let best = masked_argmax_f32(row, |a| bit(legal, a));
        debug_assert!(
            best.is_some(),
            "non-terminal next state without a legal action"
        );
        if let Some(a) = best {
            out[i] += disc * q_target[i * na + a];
        }
    }
}

/// Huber loss of a residual (PyTorch `HuberLoss`, `delta = 1` is smooth L1).
pub fn huber(r: f32, delta: f32) -> f32 {
    let a = r.abs();
    if a <= delta {
        0.5 * r * r
    } else {
        delta * (a - 0.5 * delta)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::dqn::rng::Rng;

    /// Three rows over three actions: a normal row, a terminal row, and a row whose illegal
    /// action has the highest online Q.
    pub(crate) fn hand_batch() -> (Batch, Vec<f32>, Vec<f32>) {
        let mut batch = Batch::new(3, 1, 3);
        batch.rewards.copy_from_slice(&[-1.0, -2.0, -3.0]);
        batch.discounts.copy_from_slice(&[0.9, 0.0, 0.5]);
        batch.next_legal.copy_from_slice(&[0b111, 0b000, 0b101]);
        let q_online = vec![
            1.0, 5.0, 2.0, /**/ 7.0, 8.0, 9.0, /**/ 1.0, 100.0, 2.0,
        ];
        let q_target = vec![
            10.0, 20.0, 30.0, /**/ 50.0, 60.0, 70.0, /**/ 4.0, 1000.0, 6.0,
        ];
        (batch, q_online, q_target)
    }

    #[test]
    fn double_dqn_target_takes_argmax_from_online_and_value_from_target() {
        let (batch, q_online, q_target) = hand_batch();
        let mut y = [0.0; 3];
        td_targets(&q_online, &q_target, &batch, &mut y);
        // Row 0: argmax online = 1 -> -1 + 0.9 * 20. Row 1: terminal -> r. Row 2: action 1 is
        // illegal although it has the largest online and target Q -> a* = 2 -> -3 + 0.5 * 6.
        assert_eq!(y, [-1.0 + 0.9 * 20.0, -2.0, 0.0]);
        // Vanilla DQN (select with the target net): row 0 -> 30, row 2 still avoids action 1.
        td_targets(&q_target, &q_target, &batch, &mut y);
        assert_eq!(y, [-1.0 + 0.9 * 30.0, -2.0, 0.0]);
    }

    #[test]
    fn an_illegal_action_is_never_the_bootstrap_action() {
        // Random rows: the illegal action always gets the largest online Q; the target value
        // of each action is its index, so y reveals the chosen action.
        let mut rng = Rng::new(11, 0);
        let na = 130;
        let mut batch = Batch::new(64, 1, na);
        let mut q_online = vec![0.0; 64 * na];
        let q_target: Vec<f32> = (0..64 * na).map(|k| (k % na) as f32).collect();
        let w = batch.mask_words();
        for i in 0..64 {
            batch.rewards[i] = 0.0;
            batch.discounts[i] = 1.0;
            let banned = rng.below(na);
            for a in 0..na {
                q_online[i * na + a] = rng.uniform(-1.0, 1.0);
                if a != banned && rng.unit_f32() < 0.5 {
                    batch.next_legal[i * w + a / 64] |= 1 << (a % 64);
                }
            }
            q_online[i * na + banned] = 1e9;
            if batch.legal(i).iter().all(|&m| m == 0) {
                let a = (banned + 1) % na;
                batch.next_legal[i * w + a / 64] |= 1 << (a % 64);
            }
        }
        let mut y = vec![0.0; 64];
        td_targets(&q_online, &q_target, &batch, &mut y);
        for i in 0..64 {
            let a = y[i] as usize;
            assert!(bit(batch.legal(i), a), "row {i}: picked illegal action {a}");
            let best = (0..na)
                .filter(|&a| bit(batch.legal(i), a))
                .max_by(|&x, &y| q_online[i * na + x].total_cmp(&q_online[i * na + y]))
                .unwrap();
            assert_eq!(a, best);
        }
    }

    #[test]
    fn huber_is_quadratic_then_linear() {
        assert_eq!(huber(0.5, 1.0), 0.125);
        assert_eq!(huber(-3.0, 1.0), 2.5);
        assert_eq!(huber(3.0, 2.0), 4.0);
    }
}
