//! Masked argmax over Q-values (the last step of every learned decision, docs/DESIGN.md §5).

/// Index of the highest `q[i]` with `legal(i)`, ties to the lowest index; `None` when no
/// index is legal. NaN is never selected (a legal NaN counts as masked); `-inf` can be.
pub fn masked_argmax_f32(q: &[f32], legal: impl Fn(usize) -> bool) -> Option<usize> {
    let mut best: Option<(usize, f32)> = None;
    for (i, &v) in q.iter().enumerate() {
        if v.is_nan() || !legal(i) {
            continue;
        }
        match best {
            Some((_, b)) if v <= b => {}
            _ => best = Some((i, v)),
        }
    }
    best.map(|(i, _)| i)
}

/// Index of the highest `q[i]` with `legal(i)`, ties to the lowest index; `None` when no
/// index is legal. The decision step of the int8 network: integer only.
///
/// `legal` is asked only about an index that would win (the first one, or a strictly
/// higher value): on a core without an FPU most of a decision's 130 indices then cost a
/// compare and no mask lookup.
pub fn masked_argmax_i32(q: &[i32], legal: impl Fn(usize) -> bool) -> Option<usize> {
    let mut best: Option<(usize, i32)> = None;
    for (i, &v) in q.iter().enumerate() {
        let wins = match best {
            Some((_, b)) => v > b,
            None => true,
        };
        if wins && legal(i) {
            best = Some((i, v));
        }
    }
    best.map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_f32_basic_and_ties() {
        let q = [1.0, 3.0, 2.0, 3.0];
        assert_eq!(masked_argmax_f32(&q, |_| true), Some(1));
        assert_eq!(masked_argmax_f32(&q, |i| i != 1), Some(3));
        assert_eq!(masked_argmax_f32(&q, |i| i == 0 || i == 2), Some(2));
    }

    #[test]
    fn test_f32_all_masked_and_empty() {
        assert_eq!(masked_argmax_f32(&[1.0, 2.0], |_| false), None);
        assert_eq!(masked_argmax_f32(&[], |_| true), None);
    }

    #[test]
    fn test_f32_nan_and_inf() {
        let q = [f32::NAN, 0.5, f32::NAN];
        assert_eq!(masked_argmax_f32(&q, |_| true), Some(1));
        // NaN first must not poison the comparison for later values.
        let q = [f32::NAN, -1.0, 2.0];
        assert_eq!(masked_argmax_f32(&q, |_| true), Some(2));
        assert_eq!(masked_argmax_f32(&[f32::NAN; 3], |_| true), None);
        let q = [f32::NEG_INFINITY, f32::NEG_INFINITY];
        assert_eq!(masked_argmax_f32(&q, |_| true), Some(0));
        let q = [1.0, f32::INFINITY, f32::NAN];
        assert_eq!(masked_argmax_f32(&q, |_| true), Some(1));
        // -0.0 and 0.0 compare equal: the lower index wins.
        assert_eq!(masked_argmax_f32(&[-0.0, 0.0], |_| true), Some(0));
    }

    #[test]
    fn test_i32() {
        let q = [i32::MIN, 7, 7, -3];
        assert_eq!(masked_argmax_i32(&q, |_| true), Some(1));
        assert_eq!(masked_argmax_i32(&q, |i| i != 1), Some(2));
        assert_eq!(masked_argmax_i32(&q, |i| i == 0), Some(0));
        assert_eq!(masked_argmax_i32(&q, |_| false), None);
        assert_eq!(masked_argmax_i32(&[], |_| true), None);
    }
}
