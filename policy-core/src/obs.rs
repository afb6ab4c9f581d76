//! The ego-centric observation of one UAV (docs/DESIGN.md §5), every feature in `[0, 1]`:
//!
//! | offset | features | meaning |
//! |---|---|---|
//! | 0 | 2 | own cell `i / (N-1)`, `j / (N-1)` |
//! | 2 | 2 | own margin `beta / e_max`, own battery `e / e_max` (1 with the battery off) |
//! | 4 | 3 (U-1) | each other UAV in index order: `i / (N-1)`, `j / (N-1)`, `beta / e_max` |
//! | 4 + 3(U-1) | L | cluster ages `A_l / A_max` |
//! | 4 + 3(U-1) + L | L | 1 if an earlier UAV claimed cluster `l` in this slot |
//!
//! One network serves every UAV (parameter sharing) because the layout is relative to the
//! deciding UAV.
//!
//! Every feature is an integer over a fixed denominator ([`World::observation_denominators`]:
//! `N - 1`, `e_max`, `A_max` or 1), so a quantiser can represent it exactly.

pub use crate::config::obs_dim;
use crate::world::World;

impl World {
    /// Observation length of this world.
    pub fn obs_dim(&self) -> usize {
        obs_dim(self.n_uavs(), self.n_clusters())
    }

    /// Writes UAV `u`'s observation into `out`; returns the number of features written
    /// (`obs_dim()`, or fewer if `out` is short; 0 for an unknown UAV).
    pub fn observe(&self, u: usize, out: &mut [f32]) -> usize {
        if u >= self.n_uavs() {
            return 0;
        }
        let cfg = self.config();
        let span = f32::from(cfg.grid_n) - 1.0;
        let e_max = f32::from(cfg.battery_quanta);
        let a_max = f32::from(cfg.age_max);
        let battery_on = cfg.battery_enabled;
        let frac = |v: i32| -> f32 {
            if !battery_on {
                return 1.0;
            }
            (v as f32 / e_max).clamp(0.0, 1.0)
        };
        let mut w = Writer { out, n: 0 };
        let uavs = self.uavs();
        if let Some(me) = uavs.get(u) {
            w.push(f32::from(me.cell[0]) / span);
            w.push(f32::from(me.cell[1]) / span);
            w.push(frac(self.beta(u)));
            w.push(frac(me.battery));
        }
        for (v, other) in uavs.iter().enumerate() {
            if v == u {
                continue;
            }
            w.push(f32::from(other.cell[0]) / span);
            w.push(f32::from(other.cell[1]) / span);
            w.push(frac(self.beta(v)));
        }
        for &a in self.ages() {
            w.push(f32::from(a) / a_max);
        }
        let claimed = self.claimed();
        for l in 0..self.n_clusters() {
            w.push(if (claimed >> l) & 1 == 1 { 1.0 } else { 0.0 });
        }
        w.n
    }

    /// Writes UAV `u`'s observation as integer numerators: feature `i` of [`World::observe`]
    /// is exactly `num[i] as f32 / den[i] as f32` with the denominators of
    /// [`World::observation_denominators`] (margins and batteries clamped to `[0, e_max]` as
    /// the f32 features are clamped to `[0, 1]`; 1 over 1 with the battery off). Returns the
    /// number written, as [`World::observe`]. The integer network decides from these without
    /// a float division ([`crate::nn::MlpQView::decide_fractions`]).
    pub fn observe_fractions(&self, u: usize, out: &mut [u16]) -> usize {
        if u >= self.n_uavs() {
            return 0;
        }
        let cfg = self.config();
        let e_max = i32::from(cfg.battery_quanta);
        let battery_on = cfg.battery_enabled;
        let frac = |v: i32| -> u16 {
            if !battery_on {
                return 1;
            }
            v.clamp(0, e_max) as u16
        };
        let mut n = 0;
        let mut push = |v: u16| {
            if let Some(slot) = out.get_mut(n) {
                *slot = v;
                n += 1;
            }
        };
        let uavs = self.uavs();
        if let Some(me) = uavs.get(u) {
            push(u16::from(me.cell[0]));
            push(u16::from(me.cell[1]));
            push(frac(self.beta(u)));
            push(frac(me.battery));
        }
        for (v, other) in uavs.iter().enumerate() {
            if v == u {
                continue;
            }
            push(u16::from(other.cell[0]));
            push(u16::from(other.cell[1]));
            push(frac(self.beta(v)));
        }
        for &a in self.ages() {
            push(a);
        }
        let claimed = self.claimed();
        for l in 0..self.n_clusters() {
            push(((claimed >> l) & 1) as u16);
        }
        n
    }

    /// Writes, for each feature of [`World::observe`], the denominator `d` such that the
    /// feature is always `k / d` for an integer `k` in `[0, d]`; returns the number written
    /// (as [`World::observe`]; 0 for a world without UAVs).
    pub fn observation_denominators(&self, out: &mut [u16]) -> usize {
        let cfg = self.config();
        let span = u16::from(cfg.grid_n).saturating_sub(1).max(1);
        let e_max = if cfg.battery_enabled {
            cfg.battery_quanta.max(1)
        } else {
            1
        };
        let a_max = cfg.age_max.max(1);
        let (u, l) = (self.n_uavs(), self.n_clusters());
        if u == 0 {
            return 0;
        }
        let layout = [span, span, e_max, e_max]
            .into_iter()
            .chain((1..u).flat_map(|_| [span, span, e_max]))
            .chain((0..l).map(|_| a_max))
            .chain((0..l).map(|_| 1));
        let mut n = 0;
        for (slot, d) in out.iter_mut().zip(layout) {
            *slot = d;
            n += 1;
        }
        n
    }
}

struct Writer<'a> {
    out: &'a mut [f32],
    n: usize,
}

impl Writer<'_> {
    fn push(&mut self, v: f32) {
        if let Some(slot) = self.out.get_mut(self.n) {
            *slot = v;
            self.n += 1;
        }
    }
}
