//! cargo-fuzz target for the flight controller's fleet view (`policy_core::fleet`): arbitrary
//! telemetry, as decoded frames and as raw bytes through the decoder, interleaved with turns.
//!
//! The input is a script: each step's first byte picks what arrives next (a UAV state report,
//! a base-station chunk, an own position, raw bytes for the stream decoder, or a decision),
//! the following bytes fill its fields. Properties checked:
//! * nothing panics;
//! * a decision is of the slot of a turn and commands a cell on the grid at most one move away;
//! * a hold, a return home or a decision on stale ages never grants;
//! * a policy decision is legal under the view's own shield mask;
//! * a slot is decided once: asking again gives the same decision;
//! * a second view fed the same frames undecoded (`parse_raw` / `Decoder::decode_raw`,
//!   `FleetView::on_raw`, the flight controller's path) makes the same decisions from the same
//!   world and counts the same, but for frames of other messages, which it refuses instead
//!   of ignoring.
#![no_main]

use libfuzzer_sys::fuzz_target;
use policy_core::fleet::payload::{BaseStation, UavReport, AGES_PER_CHUNK, BASE_STATION_SYSID};
use policy_core::fleet::{DecisionKind, FleetView, ViewConfig};
use policy_core::grid::{cell_offset_m, manhattan};
use policy_core::policy::Greedy;
use policy_core::wire::{parse_raw, Decoder, FrameRepr, LocalPositionNed, Message, MAX_FRAME_LEN};
use policy_core::world::UavStatus;
use policy_core::{Deployment, Device, EpisodeMode, ScenarioConfig};

fn deployment() -> Deployment {
    let cfg = ScenarioConfig::paper();
    let l = usize::from(cfg.clusters);
    let mut devices = heapless::Vec::new();
    for i in 0..usize::from(cfg.devices) {
        let cell = [(i * 7 % 11) as u8, (i * 5 % 11) as u8];
        let _ = devices.push(Device {
            cell,
            cluster: (i % l) as u8,
            weight: 1.0 / f32::from(cfg.devices),
        });
    }
    let mut centroids = heapless::Vec::new();
    for c in 0..l {
        let (mut x, mut y, mut n) = (0.0, 0.0, 0.0);
        for d in devices.iter().filter(|d| usize::from(d.cluster) == c) {
            let p = cell_offset_m(&cfg, d.cell);
            x += p[0];
            y += p[1];
            n += 1.0;
        }
        let _ = centroids.push([x / n, y / n]);
    }
    Deployment {
        config: cfg,
        devices,
        centroids,
    }
}

struct Script<'a>(&'a [u8]);

impl Script<'_> {
    fn u8(&mut self) -> u8 {
        let (b, rest) = self.0.split_first().map_or((0, &[][..]), |(b, r)| (*b, r));
        self.0 = rest;
        b
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }
    fn small_slot(&mut self) -> u32 {
        u32::from(self.u8() % 16)
    }
}

fuzz_target!(|data: &[u8]| {
    let dep = deployment();
    let me = data.first().map_or(0, |b| b % 2);
    let Ok(mut view) = FleetView::new(
        &dep,
        EpisodeMode::Mission { slots: 2000 },
        ViewConfig::new(me),
    ) else {
        return;
    };
    let n = dep.config.grid_n;
    let l = usize::from(dep.config.clusters);
    let tau = view.tau_ms();
    let mut raw_view = view.clone();
    let mut refused = 0u32;
    let mut policy = Greedy;
    let mut raw_policy = Greedy;
    let mut decoder = Decoder::new();
    let mut raw_decoder = Decoder::new();
    // Both views get every frame: decoded, and as the bytes it encodes to, undecoded.
    // (Returns 1 when the raw view refuses the frame.)
    let apply = |view: &mut FleetView, raw_view: &mut FleetView, f: &FrameRepr| -> u32 {
        view.on_frame(f);
        let mut buf = [0u8; MAX_FRAME_LEN];
        let n = f.emit(&mut buf).expect("a frame fits MAX_FRAME_LEN");
        let (raw, _) = parse_raw(&buf[..n]).expect("an emitted frame parses");
        u32::from(raw_view.on_raw(&raw).is_err())
    };
    let mut s = Script(data.get(1..).unwrap_or(&[]));
    let mut decided: Vec<(u32, policy_core::fleet::Decision)> = Vec::new();
    while !s.0.is_empty() {
        let frame = |sysid: u8, msg: Message| FrameRepr {
            seq: 0,
            sysid,
            compid: 1,
            msg,
        };
        match s.u8() % 6 {
            0 => {
                let uav = s.u8() % 3;
                let r = UavReport {
                    slot: s.small_slot(),
                    uav,
                    cell: [s.u8() % (n + 1), s.u8() % (n + 1)],
                    battery: i32::from(s.u8()) - 20,
                    status: match s.u8() % 3 {
                        0 => UavStatus::Flying,
                        1 => UavStatus::Homing,
                        _ => UavStatus::Charging {
                            left: u32::from(s.u8()),
                        },
                    },
                    acted: s.u8() % 2 == 1,
                };
                let sysid = if s.u8() % 8 == 0 { s.u8() } else { uav + 1 };
                refused += apply(&mut view, &mut raw_view, &frame(sysid, Message::Tunnel(r.to_tunnel())));
            }
            1 => {
                let first = s.u8() % (l as u8 + 2);
                let count = (s.u8() as usize % (AGES_PER_CHUNK + 1)) as u8;
                let mut ages = [0u16; AGES_PER_CHUNK];
                for a in ages.iter_mut().take(usize::from(count)) {
                    *a = u16::from(s.u8());
                }
                let bs = BaseStation {
                    seed: u64::from(s.u8() % 3),
                    slot: s.small_slot(),
                    claimed: u64::from(s.u32()) << (s.u8() % 32),
                    turn: if s.u8() % 2 == 0 { me } else { s.u8() },
                    clusters: if s.u8() % 8 == 0 { s.u8() } else { l as u8 },
                    first,
                    count,
                    ages,
                };
                let mut t = bs.to_tunnel();
                if s.u8() % 8 == 0 {
                    t.payload_length = s.u8();
                }
                refused += apply(&mut view, &mut raw_view, &frame(BASE_STATION_SYSID, Message::Tunnel(t)));
            }
            2 => {
                let p = LocalPositionNed {
                    time_boot_ms: s.small_slot() * tau + u32::from(s.u8()),
                    x: f32::from(s.u8() as i8) * 12.5,
                    y: f32::from(s.u8() as i8) * 12.5,
                    z: -100.0,
                    vx: 0.0,
                    vy: 0.0,
                    vz: 0.0,
                };
                refused += apply(&mut view, &mut raw_view, &frame(me + 1, Message::LocalPositionNed(p)));
            }
            3 => {
                let k = usize::from(s.u8() % 64).min(s.0.len());
                let (raw, rest) = s.0.split_at(k);
                s.0 = rest;
                for f in decoder.decode(raw).flatten() {
                    view.on_frame(&f);
                }
                raw_decoder.decode_raw(raw, |f| {
                    if let Ok(f) = f {
                        if raw_view.on_raw(&f).is_err() {
                            refused += 1;
                        }
                    }
                });
            }
            _ => {
                view.reset_policy(&mut policy);
                raw_view.reset_policy(&mut raw_policy);
                let d = view.decide(&mut policy);
                assert_eq!(raw_view.decide(&mut raw_policy), d, "raw and decoded views differ");
                assert_eq!(raw_view.world().uavs(), view.world().uavs());
                assert_eq!(raw_view.world().ages(), view.world().ages());
                let (a, b) = (view.counters(), raw_view.counters());
                assert_eq!(b.ignored + refused, a.ignored, "{a:?} {b:?} {refused}");
                assert_eq!((b.applied, b.malformed), (a.applied, a.malformed));
                let Some(d) = d else {
                    continue;
                };
                // A slot of a mission is decided once: asked again (a duplicated turn), the
                // view repeats that decision, made from the state it had then.
                let mission = view.missions();
                if let Some((_, earlier)) = decided
                    .iter()
                    .find(|(m, e)| *m == mission && e.slot == d.slot)
                {
                    assert_eq!(*earlier, d, "slot {} decided twice", d.slot);
                    continue;
                }
                let w = view.world();
                let cell = w.uav(usize::from(me)).map(|u| u.cell).expect("own UAV");
                assert!(d.target[0] < n && d.target[1] < n);
                assert!(manhattan(cell, d.target) <= 1);
                if d.kind != DecisionKind::Policy {
                    assert_eq!(d.action.schedule, None, "{:?} granted", d.kind);
                }
                if matches!(d.kind, DecisionKind::Policy | DecisionKind::NoGrant) {
                    assert!(w.mask(usize::from(me)).is_legal(d.action), "illegal {d:?}");
                }
                decided.push((mission, d));
            }
        }
    }
});
