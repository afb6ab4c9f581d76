//! Shared fixtures of the integration tests.
#![allow(dead_code)]

use std::sync::OnceLock;

use firmware_sim::fc::{FrameSink, MissionLog};
use host_trainer::scenario::{configure, generate, Overrides, ScenarioFile};
use policy_core::shield::{Action, Move};
use policy_core::wire::FrameRepr;
use policy_core::world::World;
use policy_core::SlotReport;

/// The `paper` preset, seed 1, as `host-trainer scenario --preset paper --seed 1` writes it.
pub fn paper_scenario() -> &'static ScenarioFile {
    static FILE: OnceLock<ScenarioFile> = OnceLock::new();
    FILE.get_or_init(|| {
        let cfg = configure("paper", &Overrides::default()).expect("paper preset");
        generate(cfg, "paper", 1, 8).expect("scenario generates")
    })
}

/// A small custom scenario: 3 UAVs, 2 depots, 9x9 grid, 30 devices.
pub fn small_scenario() -> &'static ScenarioFile {
    static FILE: OnceLock<ScenarioFile> = OnceLock::new();
    FILE.get_or_init(|| {
        let o = Overrides {
            devices: Some(30),
            uavs: Some(3),
            grid: Some(9),
            depots: Some(2),
            capacity: None,
        };
        let cfg = configure("paper", &o).expect("custom preset");
        generate(cfg, "paper", 3, 2).expect("scenario generates")
    })
}

/// Every frame as emitted: the encoded form and its bytes.
#[derive(Default)]
pub struct Recorder {
    pub frames: Vec<(FrameRepr, Vec<u8>)>,
}

impl Recorder {
    pub fn bytes(&self) -> Vec<u8> {
        self.frames
            .iter()
            .flat_map(|(_, b)| b.iter().copied())
            .collect()
    }
}

impl FrameSink for Recorder {
    fn frame(&mut self, repr: &FrameRepr, bytes: &[u8]) {
        self.frames.push((*repr, bytes.to_vec()));
    }
}

/// The mission as the world saw it.
#[derive(Default, Debug, PartialEq)]
pub struct Log {
    /// `(slot, uav, cell)` of each move.
    pub moves: Vec<(u32, usize, [u8; 2])>,
    /// `(slot, uav, cluster)` of each grant.
    pub grants: Vec<(u32, usize, u8)>,
    /// `(slot, uav)` of each landing, homing start and take-off after recharge.
    pub landed: Vec<(u32, usize)>,
    pub homing: Vec<(u32, usize)>,
    pub took_off: Vec<(u32, usize)>,
    /// Cells of all UAVs after each slot.
    pub cells: Vec<Vec<[u8; 2]>>,
}

impl MissionLog for Log {
    fn action(&mut self, slot: u32, u: usize, action: Action, cell: [u8; 2]) {
        if action.mv != Move::Hover {
            self.moves.push((slot, u, cell));
        }
        if let Some(l) = action.schedule {
            self.grants.push((slot, u, l));
        }
    }

    fn slot_closed(&mut self, r: &SlotReport, world: &World) {
        for u in 0..world.n_uavs() {
            let bit = |s: u8| (s >> u) & 1 == 1;
            if bit(r.events.landed) {
                self.landed.push((r.slot, u));
            }
            if bit(r.events.started_homing) {
                self.homing.push((r.slot, u));
            }
            if bit(r.events.took_off) {
                self.took_off.push((r.slot, u));
            }
        }
        self.cells
            .push(world.uavs().iter().map(|s| s.cell).collect());
    }
}
