//! What the image reports: a digest of every frame sent, the decision trace, the mission
//! summary. The host test (`tests/tests/mcu_qemu.rs`) computes the same lines with the same
//! loop on x86-64 and compares them.

use firmware_sim::fc::{FrameKind, FrameSink, MissionLog, MissionSummary};
use heapless::Vec;
use policy_core::shield::Action;
use policy_core::wire::FrameRepr;
use policy_core::MAX_UAVS;

use crate::fmt::{report, Wide};

/// 32-bit FNV-1a.
#[derive(Clone, Copy, Debug)]
pub struct Fnv1a(u32);

impl Fnv1a {
    /// The offset basis.
    pub const fn new() -> Self {
        Fnv1a(0x811c_9dc5)
    }

    /// Folds in `bytes`.
    pub fn update(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u32::from(b)).wrapping_mul(0x0100_0193);
        }
    }

    /// The hash so far.
    pub const fn value(&self) -> u32 {
        self.0
    }
}

/// The frame sink of the image: counts the frames and hashes their bytes in send order
/// (on a board this is where the UART or radio driver goes).
#[derive(Clone, Copy, Debug)]
pub struct FrameDigest {
    hash: Fnv1a,
    count: u32,
    bytes: u64,
}

impl FrameDigest {
    /// Nothing sent yet.
    pub const fn new() -> Self {
        FrameDigest {
            hash: Fnv1a::new(),
            count: 0,
            bytes: 0,
        }
    }

    /// Frames sent.
    pub const fn count(&self) -> u32 {
        self.count
    }
}

impl FrameSink for FrameDigest {
    fn frame(&mut self, _repr: &FrameRepr, bytes: &[u8]) {
        self.hash.update(bytes);
        self.count = self.count.wrapping_add(1);
        self.bytes = self.bytes.wrapping_add(bytes.len() as u64);
    }
}

/// The decision trace: `(slot, uav, action index)` of each decision, hashed as
/// `slot` (u32 LE), `uav` (u8), `index` (u16 LE), and printed one line each after the slot
/// (outside the slot markers, so printing does not count as slot work).
#[derive(Clone, Debug)]
pub struct Trace {
    clusters: usize,
    print: bool,
    pending: Vec<(u32, u8, u16), MAX_UAVS>,
    hash: Fnv1a,
    count: u32,
}

impl Trace {
    /// A trace for a world with `clusters` clusters; `print`: one line per decision.
    pub fn new(clusters: usize, print: bool) -> Self {
        Trace {
            clusters,
            print,
            pending: Vec::new(),
            hash: Fnv1a::new(),
            count: 0,
        }
    }

    /// Prints the decisions of the slot just closed.
    pub fn flush(&mut self) {
        if self.print {
            for &(slot, u, a) in &self.pending {
                // Widened: one integer formatter (u32's) serves every line.
                report!("D {} {} {}", slot, u32::from(u), u32::from(a));
            }
        }
        self.pending.clear();
    }
}

impl MissionLog for Trace {
    fn action(&mut self, slot: u32, u: usize, action: Action, _cell: [u8; 2]) {
        let index = action.index(self.clusters) as u16;
        let u = u as u8;
        self.hash.update(&slot.to_le_bytes());
        self.hash.update(&[u]);
        self.hash.update(&index.to_le_bytes());
        self.count = self.count.wrapping_add(1);
        // At most one decision per UAV and slot, so this never fills up.
        let _ = self.pending.push((slot, u, index));
    }
}

/// Rounds `v * scale` to the nearest integer (saturating), for human-readable lines.
fn fixed(v: f64, scale: f64) -> Wide {
    let x = v * scale;
    Wide::from((if x < 0.0 { x - 0.5 } else { x + 0.5 }) as i64)
}

/// The mission summary lines (after the trace).
pub fn mission_report(s: &MissionSummary, frames: &FrameDigest, trace: &Trace, uavs: usize) {
    report!(
        "FRAMES count={} bytes={} fnv1a={:x}",
        frames.count,
        Wide::from(frames.bytes),
        frames.hash.value()
    );
    let c = &s.frames;
    report!(
        "KINDS heartbeat={} takeoff={} land={} rtl={} grant={} other={} position={} battery={}",
        c.get(FrameKind::Heartbeat),
        c.get(FrameKind::Takeoff),
        c.get(FrameKind::Land),
        c.get(FrameKind::ReturnToLaunch),
        c.get(FrameKind::UplinkGrant),
        c.get(FrameKind::OtherCommand),
        c.get(FrameKind::PositionTarget),
        c.get(FrameKind::BatteryStatus)
    );
    report!(
        "DECISIONS count={} fnv1a={:x} overrides={}",
        trace.count,
        trace.hash.value(),
        s.shield_overrides
    );
    let m = &s.metrics;
    report!(
        "SUMMARY slots={} episodes={} updates={} faults={}",
        Wide::from(m.slots),
        Wide::from(m.episodes),
        Wide::from(m.updates),
        s.faults
    );
    for (u, n) in m.recharges.iter().take(uavs).enumerate() {
        report!("RECHARGES uav={} landings={}", u, n);
    }
    report!(
        "METRICS age_sum={:x} power_sum={:x} reward_sum={:x} energy_j={:x}",
        m.age_sum.to_bits(),
        m.power_sum.to_bits(),
        m.reward_sum.to_bits(),
        m.energy_j.to_bits()
    );
    report!(
        "HUMAN ergodic_age_milli={} ergodic_power_nw={} reward={} energy_per_update_j={}",
        fixed(m.ergodic_age(), 1000.0),
        fixed(m.ergodic_power_mw(), 1.0e6),
        fixed(m.reward_per_episode(), 1.0),
        fixed(m.energy_per_update_j(), 1.0)
    );
}
