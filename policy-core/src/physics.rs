//! The paper's physics (§II, eqs. 1–8), in f32 with `libm` only, so every target computes the
//! same bits. Each function cites its equation and its units.

use crate::config::{ConfigError, Param, Physics, ScenarioConfig, StartMode};

/// `2^(M/B) - 1`: the SNR needed to deliver `M` bits in one second over bandwidth `B`
/// (Shannon, eq. 1 solved for the SNR).
pub fn snr_threshold(p: &Physics) -> f32 {
    fmath::exp2f(p.update_bits / p.bandwidth_hz) - 1.0
}

/// Eq. (2): transmit power of a device at horizontal distance² `d2` (m²) from the serving UAV,
/// `P_k = (2^(M/B) - 1) sigma^2 / g0 * (d^2 + h_u^2)`, in **mW**.
pub fn device_tx_power_mw(p: &Physics, d2: f32) -> f32 {
    tx_power_coefficient_mw(p) * (d2 + p.uav_height_m * p.uav_height_m)
}

/// The factor of eq. (2) in mW per m² of squared slant distance.
pub fn tx_power_coefficient_mw(p: &Physics) -> f32 {
    snr_threshold(p) * p.noise_w / p.g0 * 1000.0
}

/// UAV–BS channel gain, `g_uBS = g0 / ((h_u - h_BS)^2 + |c_u|^2)`, for a UAV whose cell centre
/// lies at squared horizontal distance `c2` (m²) from the BS.
pub fn uav_bs_gain(p: &Physics, c2: f32) -> f32 {
    let dh = p.uav_height_m - p.bs_height_m;
    p.g0 / (dh * dh + c2)
}

/// Eq. (4): relay energy of one scheduled slot, `E_u = sigma^2 / g_uBS * (2^(M/B) - 1)`
/// (paper energy unit, as `E_max`).
pub fn relay_energy(p: &Physics, c2: f32) -> f32 {
    p.noise_w / uav_bs_gain(p, c2) * snr_threshold(p)
}

/// Eq. (7), Zeng et al.: rotary-wing propulsion power at speed `v` (m/s), in W:
/// `P(v) = P0 (1 + 3 v²/s_tip²) + P1 (sqrt(1 + v⁴/(4 s0⁴)) - v²/(2 s0²))^½ + ½ d0 rho mu0 Z v³`.
///
/// With `s0 = 0.002` the bracket cancels catastrophically (0 even in f64), so it is evaluated
/// as the algebraically equal `1 / (sqrt(1 + x²) + x)` with `x = v² / (2 s0²)`.
pub fn propulsion_power_w(p: &Physics, v: f32) -> f32 {
    let blade = p.p0_w * (1.0 + 3.0 * v * v / (p.tip_speed_mps * p.tip_speed_mps));
    let x = v * v / (2.0 * p.induced_velocity_mps * p.induced_velocity_mps);
    let bracket = 1.0 / (fmath::sqrtf(1.0 + x * x) + x);
    let induced = p.p1_w * fmath::sqrtf(bracket);
    let parasite =
        0.5 * p.drag_ratio * p.air_density * p.rotor_solidity * p.rotor_area_m2 * v * v * v;
    blade + induced + parasite
}

/// Quanta per paper energy unit, `e_max / E_max`.
pub fn quanta_per_energy(cfg: &ScenarioConfig) -> f32 {
    f32::from(cfg.battery_quanta) / cfg.physics.battery_energy
}

/// Battery costs per slot in quanta (eq. 3) and the derived margins of §III-B.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct EnergyCosts {
    /// `e_F(v)`: flight quanta of a move slot, `(e_max/E_max) P(v)` (no tau factor, as the paper).
    pub flight_move: f32,
    /// `e_F(0)`: flight quanta of a hover slot.
    pub flight_hover: f32,
    /// Relay quanta per unit of `(h_u-h_BS)² + |c|²`: `e_R(c) = relay_coef * ((h_u-h_BS)² + |c|²)`.
    pub relay_coef: f32,
    /// `(h_u - h_BS)²`.
    pub dh2: f32,
    /// Largest squared BS distance of any cell centre (m²).
    pub max_c2: f32,
    /// `c_move = ceil(e_F(v) + max over the grid of e_R)`: quanta reserved per cell of the way home.
    pub c_move: i32,
}

impl EnergyCosts {
    /// The costs of a configuration.
    pub fn new(cfg: &ScenarioConfig) -> Self {
        let p = &cfg.physics;
        let q = quanta_per_energy(cfg);
        let dh = p.uav_height_m - p.bs_height_m;
        let corner = crate::grid::cell_offset_m(cfg, [0, 0]);
        let max_c2 = corner[0] * corner[0] + corner[1] * corner[1];
        let flight_move = q * propulsion_power_w(p, p.speed_mps);
        let flight_hover = q * propulsion_power_w(p, 0.0);
        let relay_coef = q * p.noise_w / p.g0 * snr_threshold(p);
        let max_relay = relay_coef * (dh * dh + max_c2);
        Self {
            flight_move,
            flight_hover,
            relay_coef,
            dh2: dh * dh,
            max_c2,
            c_move: ceil_quanta(flight_move + max_relay),
        }
    }

    /// Whether every derived quantity is a finite number that fits the battery arithmetic.
    pub fn is_finite(&self) -> bool {
        let limit = 1.0e6;
        [
            self.flight_move,
            self.flight_hover,
            self.relay_coef,
            self.max_c2,
        ]
        .iter()
        .all(|v| v.is_finite() && *v >= 0.0)
            && self.flight_move + self.relay_coef * (self.dh2 + self.max_c2) < limit
            && self.flight_hover + self.relay_coef * (self.dh2 + self.max_c2) < limit
    }

    /// `e_R` in quanta for a UAV at squared BS distance `c2`.
    pub fn relay_quanta(&self, c2: f32) -> f32 {
        self.relay_coef * (self.dh2 + c2)
    }

    /// Eq. (3): quanta spent in one slot: `ceil(e_R + e_F)` when scheduling, `ceil(e_F)` otherwise.
    pub fn slot_cost(&self, moved: bool, scheduled: bool, c2_after: f32) -> i32 {
        let flight = if moved {
            self.flight_move
        } else {
            self.flight_hover
        };
        if scheduled {
            ceil_quanta(flight + self.relay_quanta(c2_after))
        } else {
            ceil_quanta(flight)
        }
    }

    /// The dearest non-homing slot: `max(hover cost, 2 c_move)`. A UAV whose margin falls below
    /// this must recharge (paper mode: the episode ends; mission mode: it flies home).
    pub fn recharge_threshold(&self) -> i32 {
        let hover = ceil_quanta(self.flight_hover + self.relay_quanta(self.max_c2));
        hover.max(2 * self.c_move)
    }
}

/// `ceil` into whole quanta; inputs are finite and bounded by validation. The same integer as
/// `libm::ceilf(x) as i32` for every `f32` (NaN to 0, out of range saturated), without the
/// software `ceilf`: truncation is the ceiling unless it fell below `x`. Every shield mask
/// calls this ten times.
fn ceil_quanta(x: f32) -> i32 {
    let t = x as i32;
    if (t as f32) < x {
        t.saturating_add(1)
    } else {
        t
    }
}

/// UAV propulsion + relay energy of one slot in joules: `P(v) tau` (tau = d_g / v) plus `E_u`
/// when scheduling. Used for the energy-per-update metric.
pub fn slot_energy_j(cfg: &ScenarioConfig, moved: bool, scheduled: bool, c2_after: f32) -> f32 {
    let p = &cfg.physics;
    let tau = cfg.cell_m / p.speed_mps;
    let v = if moved { p.speed_mps } else { 0.0 };
    let relay = if scheduled {
        relay_energy(p, c2_after)
    } else {
        0.0
    };
    propulsion_power_w(p, v) * tau + relay
}

impl ScenarioConfig {
    /// Checks every size and constant ([`ScenarioConfig::check_constants`]) and the battery
    /// costs derived from them; the first problem found is returned.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.check_constants()?;
        if self.battery_enabled {
            // Every derived cost must be representable and a recharge threshold must exist
            // below a full battery, or the UAV could never leave the depot.
            let costs = EnergyCosts::new(self);
            if !costs.is_finite() {
                return Err(ConfigError::NonFinite(Param::DerivedEnergy));
            }
            // Random start cells may be as far as 2 (N - 1) cells from the nearest depot.
            let far = match self.start {
                StartMode::Depots => 0,
                StartMode::RandomCells => 2 * (i32::from(self.grid_n) - 1) * costs.c_move,
            };
            if costs.recharge_threshold() + far >= i32::from(self.battery_quanta) {
                return Err(ConfigError::BatteryTooSmall);
            }
        }
        Ok(())
    }
}

/// The physics' float functions: `libm` (the default: the same bits on every target), or
/// `micromath`'s approximations with the `fast-math` feature. `ceil` and `round` stay on
/// `libm` either way: they are exact, and cheap in integer arithmetic.
mod fmath {
    #[cfg(not(feature = "fast-math"))]
    pub(super) fn sqrtf(x: f32) -> f32 {
        libm::sqrtf(x)
    }
    #[cfg(not(feature = "fast-math"))]
    pub(super) fn exp2f(x: f32) -> f32 {
        libm::exp2f(x)
    }
    #[cfg(feature = "fast-math")]
    pub(super) fn sqrtf(x: f32) -> f32 {
        micromath::F32Ext::sqrt(x)
    }
    #[cfg(feature = "fast-math")]
    pub(super) fn exp2f(x: f32) -> f32 {
        micromath::F32Ext::exp(x * core::f32::consts::LN_2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::TABLE_I;

    /// `ceil_quanta` is `libm::ceilf(x) as i32` on the values where they could part: around
    /// every integer, at the edges of `i32`, on specials, and on a sweep of bit patterns.
    #[test]
    fn ceil_quanta_is_libm_ceil() {
        let check = |x: f32| {
            assert_eq!(
                ceil_quanta(x),
                libm::ceilf(x) as i32,
                "x = {x:e} ({:#x})",
                x.to_bits()
            )
        };
        for x in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            1e-45,
            -1e-45,
            8388607.5,
            8388608.0,
            16777217.0,
            2147483520.0,
            2147483648.0,
            -2147483648.0,
            -2147483904.0,
            3e38,
            -3e38,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            f32::MIN_POSITIVE,
            f32::EPSILON,
        ] {
            check(x);
        }
        for k in -2000i32..2000 {
            let v = k as f32 * 0.25;
            check(v);
            check(f32::from_bits(v.to_bits().wrapping_add(1)));
            check(f32::from_bits(v.to_bits().wrapping_sub(1)));
        }
        let mut bits = 0u32;
        for _ in 0..200_000 {
            check(f32::from_bits(bits));
            bits = bits.wrapping_add(0x0000_5a5b);
        }
    }

    fn close(a: f32, b: f32, rel: f32) -> bool {
        (a - b).abs() <= rel * b.abs()
    }

    #[test]
    fn propulsion_golden_values() {
        let moving = propulsion_power_w(&TABLE_I, 25.0);
        let hover = propulsion_power_w(&TABLE_I, 0.0);
        assert!(close(moving, 112.8759, 1e-5), "P(25) = {moving}");
        assert!(close(hover, 219.82, 1e-6), "P(0) = {hover}");
        assert!(hover > moving, "hovering costs more than moving");
    }

    #[test]
    fn propulsion_bracket_evaluated_stably() {
        // Written as in the paper, the bracket is 0 in f32; ours keeps the induced term > 0.
        let p = &TABLE_I;
        let v = 25.0f32;
        let x = v * v / (2.0 * p.induced_velocity_mps * p.induced_velocity_mps);
        let naive = libm::sqrtf(1.0 + x * x) - x;
        assert_eq!(naive, 0.0);
        let induced = propulsion_power_w(p, v) - p.p0_w * (1.0 + 3.0 * v * v / (120.0 * 120.0));
        assert!(induced > 0.0);
    }

    #[test]
    fn tx_power_golden_values() {
        let below = device_tx_power_mw(&TABLE_I, 0.0);
        let far = device_tx_power_mw(&TABLE_I, 500.0 * 500.0);
        assert!(close(below, 0.031, 1e-5), "{below}");
        assert!(close(far, 0.806, 1e-5), "{far}");
    }

    #[test]
    fn quanta_per_slot_match_table_i() {
        let cfg = ScenarioConfig::paper();
        let c = EnergyCosts::new(&cfg);
        assert_eq!(c.slot_cost(true, false, 0.0), 3);
        assert_eq!(c.slot_cost(false, false, 0.0), 5);
        assert_eq!(c.slot_cost(true, true, c.max_c2), 3);
        assert_eq!(c.slot_cost(false, true, c.max_c2), 5);
        assert_eq!(c.c_move, 3);
        assert_eq!(c.recharge_threshold(), 6);
        // The relay energy is in the model but negligible with Table I values.
        let e_r = c.relay_quanta(c.max_c2);
        assert!(e_r > 0.0 && e_r < 1e-2, "{e_r}");
    }

    #[test]
    fn relay_energy_grows_with_distance() {
        assert!(relay_energy(&TABLE_I, 1e5) > relay_energy(&TABLE_I, 0.0));
        let g = uav_bs_gain(&TABLE_I, 0.0);
        assert!(close(g, 1e-3 / (85.0 * 85.0), 1e-6));
    }

    #[test]
    fn slot_energy_uses_tau() {
        let cfg = ScenarioConfig::paper();
        let e = slot_energy_j(&cfg, true, false, 0.0);
        assert!(close(e, 112.8759 * 4.0, 1e-5), "{e}");
    }
}
