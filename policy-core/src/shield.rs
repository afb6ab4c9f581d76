//! Actions and the safety shield (paper constraint P1b, made explicit).
//!
//! An action of one UAV in one slot is `(move, schedule)`, index `a = move * (L + 1) + s` with
//! `s = 0` for no schedule and `s = l + 1` for cluster `l`. The shield masks an action when
//! (1) its move leaves the grid, (2) it would leave the battery margin `beta < 0` after the slot,
//! (3) it schedules a cluster an earlier UAV already scheduled this slot, or (4) in mission mode,
//! the UAV is flying home and the move does not bring it closer to a depot.
//!
//! Because a move towards the nearest depot never lowers `beta` (it spends at most `c_move` and
//! saves `c_move` of reserve), some action stays legal while `beta >= 0`; [`ActionMask`] always
//! has at least one legal action for a UAV that is asked to decide.

use core::fmt;

use crate::config::ScenarioConfig;
use crate::grid;
use crate::physics::EnergyCosts;

/// One of the five moves. North is +y (grid `j + 1`), East is +x (grid `i + 1`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum Move {
    /// Stay in the cell.
    Hover = 0,
    /// `j + 1`.
    North = 1,
    /// `j - 1`.
    South = 2,
    /// `i + 1`.
    East = 3,
    /// `i - 1`.
    West = 4,
}

impl Move {
    /// All moves in index order.
    pub const ALL: [Move; 5] = [
        Move::Hover,
        Move::North,
        Move::South,
        Move::East,
        Move::West,
    ];

    /// The move with index `i` (0..5).
    pub fn from_index(i: usize) -> Option<Move> {
        Move::ALL.get(i).copied()
    }

    /// The cell after this move from `cell`, or `None` if it leaves an `n x n` grid.
    pub fn apply(self, cell: [u8; 2], n: u8) -> Option<[u8; 2]> {
        let [i, j] = cell;
        match self {
            Move::Hover => Some(cell),
            Move::North => (j + 1 < n).then_some([i, j + 1]),
            Move::South => j.checked_sub(1).map(|j| [i, j]),
            Move::East => (i + 1 < n).then_some([i + 1, j]),
            Move::West => i.checked_sub(1).map(|i| [i, j]),
        }
    }
}

/// A decision of one UAV for one slot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Action {
    /// Where to fly.
    pub mv: Move,
    /// Which cluster's uplink to grant (`None`: relay nothing).
    pub schedule: Option<u8>,
}

impl Action {
    /// Hover and schedule nothing.
    pub const IDLE: Action = Action {
        mv: Move::Hover,
        schedule: None,
    };

    /// The flat index `move * (L + 1) + s`.
    pub fn index(self, clusters: usize) -> usize {
        let s = match self.schedule {
            None => 0,
            Some(l) => usize::from(l) + 1,
        };
        self.mv as usize * (clusters + 1) + s
    }

    /// The action with flat index `a`, or `None` if `a >= 5 (L + 1)`.
    pub fn from_index(a: usize, clusters: usize) -> Option<Action> {
        // `checked_add`: `per` is provably non-zero, so no division-by-zero panic is linked
        // (the MCU image's panic-never build) whatever the caller's `clusters`.
        let per = clusters.checked_add(1)?;
        let mv = Move::from_index(a / per)?;
        let s = a % per;
        Some(Action {
            mv,
            schedule: if s == 0 { None } else { Some((s - 1) as u8) },
        })
    }
}

/// Words of a [`LegalSet`]: every flat index below [`crate::MAX_ACTIONS`], and the 64 bits a
/// move's schedules can span past it.
const LEGAL_WORDS: usize = (crate::MAX_ACTIONS + 64).div_ceil(32);

/// The legal flat action indices of an [`ActionMask`] ([`ActionMask::legal_set`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LegalSet {
    words: [u32; LEGAL_WORDS],
}

impl LegalSet {
    /// Whether flat index `a` is legal (false past the mask's actions).
    #[inline]
    pub fn contains(&self, a: usize) -> bool {
        self.words
            .get(a / 32)
            .is_some_and(|w| (w >> (a % 32)) & 1 == 1)
    }

    /// ORs the 32 bits of `bits` in at bit offset `at` (bits past the set are dropped).
    fn or_at(&mut self, at: usize, bits: u32) {
        let (i, sh) = (at / 32, at % 32);
        if let Some(w) = self.words.get_mut(i) {
            *w |= bits << sh;
        }
        if sh != 0 {
            if let Some(w) = self.words.get_mut(i + 1) {
                *w |= bits >> (32 - sh);
            }
        }
    }
}

/// Which actions one UAV may take now. Legality factorises: a move may be legal without a
/// schedule and/or with one (scheduling adds relay energy), and a cluster is free or claimed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ActionMask {
    /// Bit `m`: move `m` is legal with no schedule.
    pub moves_plain: u8,
    /// Bit `m`: move `m` is legal with a schedule.
    pub moves_sched: u8,
    /// Bit `l`: cluster `l` may be scheduled (not claimed this slot).
    pub clusters: u64,
    /// `L`.
    pub n_clusters: u8,
}

impl ActionMask {
    /// A mask with exactly one legal action, `(Hover, None)`: for a UAV that does not decide.
    pub const fn idle(n_clusters: u8) -> Self {
        Self {
            moves_plain: 1,
            moves_sched: 0,
            clusters: 0,
            n_clusters,
        }
    }

    /// Number of actions `5 (L + 1)`.
    pub fn n_actions(&self) -> usize {
        5 * (usize::from(self.n_clusters) + 1)
    }

    /// Whether `a` is legal.
    pub fn is_legal(&self, a: Action) -> bool {
        let bit = 1u8 << (a.mv as u8);
        match a.schedule {
            None => self.moves_plain & bit != 0,
            Some(l) => {
                l < self.n_clusters && self.moves_sched & bit != 0 && (self.clusters >> l) & 1 == 1
            }
        }
    }

    /// Whether the action with flat index `a` is legal (false for out-of-range indices).
    pub fn is_legal_index(&self, a: usize) -> bool {
        Action::from_index(a, usize::from(self.n_clusters)).is_some_and(|act| self.is_legal(act))
    }

    /// The legal flat indices as a bit set: [`LegalSet::contains`] is
    /// [`ActionMask::is_legal_index`] without its division by `L + 1`, for a decision that
    /// tests every index (the masked argmax).
    pub fn legal_set(&self) -> LegalSet {
        let mut set = LegalSet {
            words: [0; LEGAL_WORDS],
        };
        let per = usize::from(self.n_clusters) + 1;
        let free = self.free_clusters();
        let halves = [free as u32, (free >> 32) as u32];
        for m in 0..Move::ALL.len() {
            let base = m * per;
            if self.moves_plain & (1 << m) != 0 {
                set.or_at(base, 1);
            }
            if self.moves_sched & (1 << m) != 0 {
                set.or_at(base + 1, halves[0]);
                set.or_at(base + 33, halves[1]);
            }
        }
        set
    }

    /// Whether move `m` is legal with or without a schedule.
    pub fn move_allowed(&self, m: Move) -> bool {
        (self.moves_plain | self.moves_sched) & (1 << m as u8) != 0
    }

    /// Free clusters, as a bit set restricted to `0..L`.
    fn free_clusters(&self) -> u64 {
        let all = if self.n_clusters >= 64 {
            u64::MAX
        } else {
            (1u64 << self.n_clusters) - 1
        };
        self.clusters & all
    }

    /// Number of legal actions.
    pub fn count(&self) -> u32 {
        let free = self.free_clusters().count_ones();
        self.moves_plain.count_ones() + self.moves_sched.count_ones() * free
    }

    /// The `k`-th legal action in index order (`k < count()`), else `None`.
    pub fn nth_legal(&self, mut k: u32) -> Option<Action> {
        let free = self.free_clusters();
        let nfree = free.count_ones();
        for mv in Move::ALL {
            let bit = 1u8 << mv as u8;
            if self.moves_plain & bit != 0 {
                if k == 0 {
                    return Some(Action { mv, schedule: None });
                }
                k -= 1;
            }
            if self.moves_sched & bit != 0 {
                if k < nfree {
                    return Some(Action {
                        mv,
                        schedule: Some(nth_set_bit(free, k)),
                    });
                }
                k -= nfree;
            }
        }
        None
    }

    /// Writes the mask as flags over all `5 (L + 1)` flat indices; returns how many were written.
    pub fn write_flags(&self, out: &mut [bool]) -> usize {
        let n = self.n_actions().min(out.len());
        for (a, slot) in out.iter_mut().take(n).enumerate() {
            *slot = self.is_legal_index(a);
        }
        n
    }

    /// A legal action to fall back on when a policy proposes an illegal one: the legal action
    /// with the lowest index (prefers hovering without a schedule, then the first legal move).
    pub fn fallback(&self) -> Action {
        self.nth_legal(0).unwrap_or(Action::IDLE)
    }

    /// `a` if legal, else [`ActionMask::fallback`]: how every policy's output reaches the world.
    pub fn shield(&self, a: Action) -> Action {
        if self.is_legal(a) {
            a
        } else {
            self.fallback()
        }
    }
}

/// Index of the `k`-th set bit of `bits` (k < popcount).
fn nth_set_bit(mut bits: u64, k: u32) -> u8 {
    for _ in 0..k {
        bits &= bits.wrapping_sub(1);
    }
    bits.trailing_zeros() as u8
}

/// What the shield needs to know of one deciding UAV and its world.
#[derive(Clone, Copy, Debug)]
pub struct ShieldInput<'a> {
    /// The scenario (grid, depots, whether the battery is modelled).
    pub cfg: &'a ScenarioConfig,
    /// Battery costs per slot (eq. 3).
    pub costs: &'a EnergyCosts,
    /// The UAV's cell.
    pub cell: [u8; 2],
    /// Its battery (quanta).
    pub battery: i32,
    /// Flying home to recharge (mission mode): only moves that bring it closer to a depot.
    pub homing: bool,
    /// Clusters already scheduled by earlier UAVs this slot (bit `l`).
    pub claimed: u64,
    /// `L`.
    pub n_clusters: u8,
}

/// The shield rule: the mask of one deciding UAV (the module docs list the four conditions).
/// A move is kept for a plain slot or a scheduling slot when the battery after that slot still
/// covers the flight home from the new cell; a homing UAV only moves closer to a depot; the
/// clusters are those no earlier UAV claimed. Never empty while `beta >= 0`; should it be
/// (unreachable, see the module docs), hovering idle is the least harm.
pub fn mask(s: &ShieldInput<'_>) -> ActionMask {
    let l = s.n_clusters;
    let here = home_distance(s);
    let roomy = roomy(s);
    let mut plain = 0u8;
    let mut sched = 0u8;
    for mv in Move::ALL {
        let (p, q) = kept(s, mv, here, roomy);
        let bit = 1u8 << mv as u8;
        if p {
            plain |= bit;
        }
        if q {
            sched |= bit;
        }
    }
    let mask = ActionMask {
        moves_plain: plain,
        moves_sched: sched,
        clusters: cluster_set(usize::from(l)) & !s.claimed,
        n_clusters: l,
    };
    if mask.count() == 0 {
        return ActionMask::idle(l);
    }
    mask
}

/// The way home from the UAV's cell when it flies home ([`kept`]'s `here`), else 0.
fn home_distance(s: &ShieldInput<'_>) -> u32 {
    if s.homing {
        grid::depot_distance(s.cfg.grid_n, s.cfg.depots, s.cell)
    } else {
        0
    }
}

/// The rule of [`mask`] for one move: whether it is kept for a plain slot and for a
/// scheduling slot. It must stay on the grid; a homing UAV must come closer to a depot than
/// `here` ([`home_distance`]); and the battery after the slot must still cover the flight
/// home from the new cell. With `roomy` ([`roomy`]), or with the battery off and not homing,
/// every move on the grid is kept.
#[inline(always)]
fn kept(s: &ShieldInput<'_>, mv: Move, here: u32, roomy: bool) -> (bool, bool) {
    let n = s.cfg.grid_n;
    let Some(next) = mv.apply(s.cell, n) else {
        return (false, false);
    };
    if roomy || (!s.cfg.battery_enabled && !s.homing) {
        return (true, true);
    }
    let h_next = grid::depot_distance(n, s.cfg.depots, next);
    if s.homing && h_next >= here {
        return (false, false);
    }
    if !s.cfg.battery_enabled {
        return (true, true);
    }
    let costs = s.costs;
    let moved = mv != Move::Hover;
    let p = grid::cell_offset_m(s.cfg, next);
    let c2 = p[0] * p[0] + p[1] * p[1];
    let reserve = h_next as i32 * costs.c_move;
    // A plain slot's cost does not depend on the cell.
    (
        s.battery - costs.slot_cost(moved, false, 0.0) - reserve >= 0,
        s.battery - costs.slot_cost(moved, true, c2) - reserve >= 0,
    )
}

/// With a battery that covers the dearest slot (scheduling from the far corner) and the
/// longest way home on the grid (2 (N - 1) cells), every move on the grid is kept for both
/// kinds of slot: [`mask`]'s per-move checks could not fail.
fn roomy(s: &ShieldInput<'_>) -> bool {
    let costs = s.costs;
    s.cfg.battery_enabled && !s.homing && {
        let dearest = costs
            .slot_cost(true, true, costs.max_c2)
            .max(costs.slot_cost(false, true, costs.max_c2));
        let longest = 2 * i64::from(s.cfg.grid_n.saturating_sub(1));
        i64::from(s.battery) - i64::from(dearest) - longest * i64::from(costs.c_move) >= 0
    }
}

/// Whether `mask(s)` allows `a`, without the whole mask when it does: the rule of [`mask`]
/// for `a`'s move (`kept`) and cluster alone, and the mask only when that rule refuses `a`
/// (a mask left empty by the rule is [`ActionMask::idle`], whose hovering the rule refuses).
/// For a caller that checks one proposed action, as a plant checks a command it received.
pub fn allows(s: &ShieldInput<'_>, a: Action) -> bool {
    allowed_by_rule(s, a) || mask(s).is_legal(a)
}

fn allowed_by_rule(s: &ShieldInput<'_>, a: Action) -> bool {
    if let Some(l) = a.schedule {
        let free = cluster_set(usize::from(s.n_clusters)) & !s.claimed;
        if l >= s.n_clusters || (free >> l) & 1 == 0 {
            return false;
        }
    }
    let (plain, sched) = kept(s, a.mv, home_distance(s), roomy(s));
    if a.schedule.is_some() {
        sched
    } else {
        plain
    }
}

/// The set of clusters `0..l` (bit `l`), all 64 for `l >= 64`.
pub const fn cluster_set(l: usize) -> u64 {
    if l >= 64 {
        u64::MAX
    } else {
        (1u64 << l) - 1
    }
}

/// Why the world refused an action.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ActError {
    /// No such UAV.
    NoSuchUav(u8),
    /// The UAV has already acted in this slot, or is landed and does not decide.
    NotDeciding(u8),
    /// The shield masks this action.
    Illegal,
}

impl fmt::Display for ActError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ActError::NoSuchUav(u) => write!(f, "no UAV {u} in this scenario"),
            ActError::NotDeciding(u) => write!(f, "UAV {u} does not decide now"),
            ActError::Illegal => f.write_str("the safety shield masks this action"),
        }
    }
}

impl core::error::Error for ActError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_index_round_trips() {
        for l in [1usize, 10, 25, 64] {
            for a in 0..5 * (l + 1) {
                let act = Action::from_index(a, l).unwrap();
                assert_eq!(act.index(l), a);
            }
            assert_eq!(Action::from_index(5 * (l + 1), l), None);
        }
        assert_eq!(Action::IDLE.index(25), 0);
    }

    #[test]
    fn moves_stay_on_grid() {
        assert_eq!(Move::West.apply([0, 3], 11), None);
        assert_eq!(Move::South.apply([3, 0], 11), None);
        assert_eq!(Move::East.apply([10, 3], 11), None);
        assert_eq!(Move::North.apply([3, 10], 11), None);
        assert_eq!(Move::North.apply([3, 4], 11), Some([3, 5]));
        assert_eq!(Move::East.apply([3, 4], 11), Some([4, 4]));
    }

    #[test]
    fn mask_count_and_nth_agree_with_is_legal() {
        let mask = ActionMask {
            moves_plain: 0b10101,
            moves_sched: 0b00111,
            clusters: 0b1011_0110,
            n_clusters: 8,
        };
        let legal: heapless::Vec<usize, 64> = (0..mask.n_actions())
            .filter(|&a| mask.is_legal_index(a))
            .collect();
        assert_eq!(legal.len() as u32, mask.count());
        for (k, &a) in legal.iter().enumerate() {
            assert_eq!(mask.nth_legal(k as u32).unwrap().index(8), a);
        }
        assert_eq!(mask.nth_legal(mask.count()), None);
        let mut flags = [false; 45];
        assert_eq!(mask.write_flags(&mut flags), 45);
        assert_eq!(flags.iter().filter(|&&f| f).count() as u32, mask.count());
    }

    proptest::proptest! {
        /// The bit set answers exactly as `is_legal_index`, for every index of every mask
        /// shape (any moves, any cluster set, clusters bits past `L` included), and past
        /// the last action.
        #[test]
        fn legal_set_is_is_legal_index(
            plain in 0u8..32,
            sched in 0u8..32,
            clusters in proptest::prelude::any::<u64>(),
            l in 1u8..=(crate::MAX_CLUSTERS as u8),
        ) {
            let mask = ActionMask { moves_plain: plain, moves_sched: sched, clusters, n_clusters: l };
            let set = mask.legal_set();
            for a in 0..mask.n_actions() + 70 {
                proptest::prop_assert_eq!(set.contains(a), mask.is_legal_index(a), "index {}", a);
            }
        }
    }

    /// The shield rule as the module docs state it, move by move, without [`mask`]'s
    /// shortcuts: the reference the fast rule is checked against.
    fn mask_by_the_rule(s: &ShieldInput<'_>) -> ActionMask {
        let n = s.cfg.grid_n;
        let home = |cell| grid::depot_distance(n, s.cfg.depots, cell);
        let (mut plain, mut sched) = (0u8, 0u8);
        for mv in Move::ALL {
            let Some(next) = mv.apply(s.cell, n) else {
                continue;
            };
            let bit = 1u8 << mv as u8;
            if s.homing && home(next) >= home(s.cell) {
                continue;
            }
            if !s.cfg.battery_enabled {
                plain |= bit;
                sched |= bit;
                continue;
            }
            let p = grid::cell_offset_m(s.cfg, next);
            let c2 = p[0] * p[0] + p[1] * p[1];
            let reserve = home(next) as i32 * s.costs.c_move;
            let moved = mv != Move::Hover;
            if s.battery - s.costs.slot_cost(moved, false, c2) - reserve >= 0 {
                plain |= bit;
            }
            if s.battery - s.costs.slot_cost(moved, true, c2) - reserve >= 0 {
                sched |= bit;
            }
        }
        let m = ActionMask {
            moves_plain: plain,
            moves_sched: sched,
            clusters: cluster_set(usize::from(s.n_clusters)) & !s.claimed,
            n_clusters: s.n_clusters,
        };
        if m.count() == 0 {
            ActionMask::idle(s.n_clusters)
        } else {
            m
        }
    }

    /// The paper's scenario with this grid, depot count, cell size and battery switch, and its
    /// energy costs (the states of the shield's property tests).
    fn paper_with(
        grid_n: u8,
        depots: u8,
        cell_m: f32,
        battery_enabled: bool,
    ) -> (crate::config::ScenarioConfig, crate::physics::EnergyCosts) {
        let mut cfg = crate::config::ScenarioConfig::paper();
        cfg.grid_n = grid_n;
        cfg.depots = depots;
        cfg.cell_m = cell_m;
        cfg.battery_enabled = battery_enabled;
        let costs = crate::physics::EnergyCosts::new(&cfg);
        (cfg, costs)
    }

    proptest::proptest! {
        /// [`mask`] (with its shortcut for a roomy battery) gives the rule's mask for every
        /// cell, battery, homing flag, depot count and grid of the paper's physics, battery on
        /// and off.
        #[test]
        fn mask_is_the_rule(
            grid_n in 2u8..=16,
            depots in 0u8..=4,
            x in 0u8..16,
            y in 0u8..16,
            battery in -20i32..400,
            homing: bool,
            battery_enabled in proptest::prelude::prop::bool::weighted(0.9),
            claimed in proptest::prelude::any::<u64>(),
            cell_m in 20.0f32..300.0,
        ) {
            let (cfg, costs) = paper_with(grid_n, depots, cell_m, battery_enabled);
            let input = ShieldInput {
                cfg: &cfg,
                costs: &costs,
                cell: [x % grid_n, y % grid_n],
                battery,
                homing,
                claimed,
                n_clusters: 25,
            };
            proptest::prop_assert_eq!(mask(&input), mask_by_the_rule(&input));
        }
    }

    proptest::proptest! {
        /// [`allows`] is the mask's verdict for every action (every move, no schedule and
        /// every cluster up to past `L`), in the states of `mask_is_the_rule`, the empty masks
        /// that become [`ActionMask::idle`] included.
        #[test]
        fn allows_is_the_masks_verdict(
            grid_n in 2u8..=16,
            depots in 0u8..=4,
            x in 0u8..16,
            y in 0u8..16,
            battery in -20i32..400,
            homing: bool,
            battery_enabled in proptest::prelude::prop::bool::weighted(0.9),
            claimed in proptest::prelude::any::<u64>(),
            n_clusters in 1u8..=25,
            cell_m in 20.0f32..300.0,
        ) {
            let (cfg, costs) = paper_with(grid_n, depots, cell_m, battery_enabled);
            let input = ShieldInput {
                cfg: &cfg,
                costs: &costs,
                cell: [x % grid_n, y % grid_n],
                battery,
                homing,
                claimed,
                n_clusters,
            };
            let m = mask(&input);
            for mv in Move::ALL {
                for schedule in core::iter::once(None).chain((0..n_clusters + 2).map(Some)) {
                    let a = Action { mv, schedule };
                    proptest::prop_assert_eq!(allows(&input, a), m.is_legal(a), "{:?}", a);
                }
            }
        }
    }

    #[test]
    fn shield_replaces_illegal_actions() {
        let mask = ActionMask {
            moves_plain: 0b00010,
            moves_sched: 0b00010,
            clusters: 0b1,
            n_clusters: 4,
        };
        let bad = Action {
            mv: Move::Hover,
            schedule: Some(2),
        };
        let fixed = mask.shield(bad);
        assert!(mask.is_legal(fixed));
        assert_eq!(fixed.mv, Move::North);
        let out_of_range = Action {
            mv: Move::North,
            schedule: Some(9),
        };
        assert!(!mask.is_legal(out_of_range));
        assert_eq!(ActionMask::idle(4).count(), 1);
    }
}
