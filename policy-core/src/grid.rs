//! Grid geometry: cell centres in metres, the depots at the corners, Manhattan distances and the
//! cell nearest to a point. The BS is at the centre of the `N x N` grid of cells of `cell_m`
//! metres (docs/DESIGN.md §2).

use crate::config::ScenarioConfig;

/// Horizontal offset (m, x then y) of the centre of cell `(i, j)` from the BS at the grid's
/// centre.
pub fn cell_offset_m(cfg: &ScenarioConfig, cell: [u8; 2]) -> [f32; 2] {
    let half = (f32::from(cfg.grid_n) - 1.0) * 0.5;
    [
        (f32::from(cell[0]) - half) * cfg.cell_m,
        (f32::from(cell[1]) - half) * cfg.cell_m,
    ]
}

/// The cell whose centre is `offset_m` (m, x then y, from the BS) to within a quarter cell,
/// [`cell_offset_m`] inverted; `None` off the grid, between cells, or not finite.
pub fn cell_at_offset_m(cfg: &ScenarioConfig, offset_m: [f32; 2]) -> Option<[u8; 2]> {
    let half = (f32::from(cfg.grid_n) - 1.0) * 0.5;
    let mut cell = [0u8; 2];
    for (c, &x) in cell.iter_mut().zip(&offset_m) {
        let k = x / cfg.cell_m + half;
        if !k.is_finite() || k < -0.25 || k > f32::from(cfg.grid_n) - 0.75 {
            return None;
        }
        // k + 0.5 is in [0.25, grid_n - 0.25] by the range check above: positive, so the
        // conversion (which truncates) is its floor, the nearest cell, in [0, grid_n - 1].
        let nearest = (k + 0.5) as u8;
        if (k - f32::from(nearest)).abs() > 0.25 {
            return None;
        }
        *c = nearest;
    }
    Some(cell)
}

/// Manhattan distance (cells) from `cell` to the nearest of the first `depots` depots of an
/// `n x n` grid (0 without depots).
pub fn depot_distance(n: u8, depots: u8, cell: [u8; 2]) -> u32 {
    (0..depots)
        .map(|d| manhattan(cell, depot_cell(n, d)))
        .min()
        .unwrap_or(0)
}

/// The depot nearest to `cell` (the lowest index among equals: the one a homing UAV reaches
/// first at [`depot_distance`]); depot 0 when there are none.
pub fn nearest_depot(n: u8, depots: u8, cell: [u8; 2]) -> [u8; 2] {
    (0..depots)
        .map(|d| depot_cell(n, d))
        .min_by_key(|&c| manhattan(cell, c))
        .unwrap_or_else(|| depot_cell(n, 0))
}

/// Depot `d` (0..4) of an `n x n` grid: (0,0), (N-1,N-1), (0,N-1), (N-1,0).
pub fn depot_cell(n: u8, d: u8) -> [u8; 2] {
    let m = n.saturating_sub(1);
    match d % 4 {
        0 => [0, 0],
        1 => [m, m],
        2 => [0, m],
        _ => [m, 0],
    }
}

/// Manhattan distance between two cells.
pub fn manhattan(a: [u8; 2], b: [u8; 2]) -> u32 {
    u32::from(a[0].abs_diff(b[0])) + u32::from(a[1].abs_diff(b[1]))
}

/// The cell whose centre is nearest to the point `p` (m, BS at the origin).
pub fn nearest_cell(cfg: &ScenarioConfig, p: [f32; 2]) -> [u8; 2] {
    let half = (f32::from(cfg.grid_n) - 1.0) * 0.5;
    let max = f32::from(cfg.grid_n - 1);
    let idx = |v: f32| -> u8 {
        let x = libm::roundf(v / cfg.cell_m + half);
        // NaN fails both comparisons and maps to 0.
        if x >= 0.0 {
            x.min(max) as u8
        } else {
            0
        }
    };
    [idx(p[0]), idx(p[1])]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`cell_at_offset_m`] as it was written first, with `floorf`.
    fn with_floor(cfg: &ScenarioConfig, offset_m: [f32; 2]) -> Option<[u8; 2]> {
        let half = (f32::from(cfg.grid_n) - 1.0) * 0.5;
        let mut cell = [0u8; 2];
        for (c, &x) in cell.iter_mut().zip(&offset_m) {
            let k = x / cfg.cell_m + half;
            if !k.is_finite() || k < -0.25 || k > f32::from(cfg.grid_n) - 0.75 {
                return None;
            }
            let r = libm::floorf(k + 0.5);
            if (k - r).abs() > 0.25 {
                return None;
            }
            *c = r as u8;
        }
        Some(cell)
    }

    proptest::proptest! {
        /// The cell of an offset is the one `floorf` gives, on and off the grid, near the
        /// quarter-cell bounds and at every cell centre.
        #[test]
        fn cell_at_offset_is_the_floor_of_the_nearest(
            x in -1200.0f32..1200.0,
            y in -1200.0f32..1200.0,
            i in 0u8..10,
            j in 0u8..10,
            near in -0.3f32..0.3,
        ) {
            let cfg = ScenarioConfig::paper();
            proptest::prop_assert_eq!(cell_at_offset_m(&cfg, [x, y]), with_floor(&cfg, [x, y]));
            let [cx, cy] = cell_offset_m(&cfg, [i, j]);
            let p = [cx + near * cfg.cell_m, cy - near * cfg.cell_m];
            proptest::prop_assert_eq!(cell_at_offset_m(&cfg, p), with_floor(&cfg, p));
            proptest::prop_assert_eq!(cell_at_offset_m(&cfg, [cx, cy]), Some([i, j]));
        }
    }

    #[test]
    fn cell_at_offset_refuses_what_is_not_a_number() {
        let cfg = ScenarioConfig::paper();
        for v in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            assert_eq!(cell_at_offset_m(&cfg, [v, 0.0]), None);
            assert_eq!(cell_at_offset_m(&cfg, [0.0, v]), None);
        }
    }
}
