//! Tests of the fleet view: a view fed the world's telemetry decides as the world does; stale,
//! missing, duplicated, reordered and malformed telemetry behave as documented.

use super::*;
use crate::config::ScenarioConfig;
use crate::deployment::tests::simple_deployment;
use crate::policy::{Greedy, Tour};
use crate::wire::{Decoder, Sequencer};
use crate::world::Starts;

const SLOTS: u32 = 600;

fn mission(seed: u64) -> (Deployment, World) {
    let dep = simple_deployment(ScenarioConfig::paper(), 7);
    let mut w = World::new(&dep, EpisodeMode::Mission { slots: SLOTS }).unwrap();
    w.set_starts(Starts::Random);
    w.reset(seed);
    (dep, w)
}

fn views(dep: &Deployment, w: &World) -> [FleetView; 2] {
    core::array::from_fn(|u| FleetView::new(dep, w.mode(), ViewConfig::new(u as u8)).unwrap())
}

/// Feeds `view` the frames of `telemetry_for`, through the encoder and the decoder, except
/// those `keep` refuses.
fn feed(
    view: &mut FleetView,
    w: &World,
    u: usize,
    seed: u64,
    turn: bool,
    keep: impl Fn(u8, &Message) -> bool,
) {
    let mut seqs: [Sequencer; 256] = core::array::from_fn(|i| Sequencer::new(i as u8, 1));
    let mut dec = Decoder::new();
    let mut buf = [0u8; 300];
    let tau = view.tau_ms();
    telemetry_for(w, u, seed, turn, tau, |sysid, msg| {
        let msg = msg.message();
        if !keep(sysid, &msg) {
            return;
        }
        let repr = seqs[usize::from(sysid)].frame(msg);
        let n = repr.emit(&mut buf).unwrap();
        for f in dec.decode(&buf[..n]) {
            view.on_frame(&f.unwrap());
        }
    });
}

fn all(_: u8, _: &Message) -> bool {
    true
}

/// Runs a mission in process and through the views side by side; returns the decisions the
/// views made that differ from the world's (none expected) and the slots run.
fn split_matches<P: Policy + Clone>(policy: P, seed: u64) -> (u32, u32, u32) {
    let (dep, mut w) = mission(seed);
    let mut views = views(&dep, &w);
    let mut reference = policy.clone();
    let mut theirs = [policy.clone(), policy];
    reference.reset(&w, seed);
    for (u, v) in views.iter_mut().enumerate() {
        feed(v, &w, u, seed, false, all);
        assert!(v.reset_policy(&mut theirs[u]));
        assert!(!v.reset_policy(&mut theirs[u]), "one reset per mission");
    }
    let (mut differ, mut decisions, mut recharges) = (0, 0, 0);
    while !w.is_done() {
        for u in 0..w.n_uavs() {
            if !w.needs_decision(u) {
                continue;
            }
            let mask = w.mask(u);
            let want = mask.shield(reference.decide(&w, u, &mask));
            feed(&mut views[u], &w, u, seed, true, all);
            let d = views[u].decide(&mut theirs[u]).expect("a turn");
            assert_eq!(d.kind, DecisionKind::Policy);
            assert_eq!(d.slot, w.slot());
            differ += u32::from(d.action != want);
            decisions += 1;
            w.act(u, want).unwrap();
            if d.action == want {
                assert_eq!(Some(d.target), w.uav(u).map(|s| s.cell));
            }
        }
        recharges += w.end_slot().events.landed.count_ones();
    }
    (differ, decisions, recharges)
}

#[test]
fn views_decide_as_the_world_for_greedy_and_tour() {
    for seed in [3, 11] {
        let (differ, decisions, recharges) = split_matches(Greedy, seed);
        assert_eq!(differ, 0, "GA, seed {seed}");
        assert!(
            decisions > SLOTS && recharges > 0,
            "{decisions} decisions, {recharges} recharges"
        );
        let (differ, _, _) = split_matches(Tour::new(25.0), seed);
        assert_eq!(differ, 0, "Tour, seed {seed}");
    }
}

/// A view one slot into a mission, its turn given but its own report left out.
#[test]
fn stale_own_battery_holds_then_goes_home() {
    let seed = 5;
    let (dep, mut w) = mission(seed);
    let mut v = FleetView::new(&dep, w.mode(), ViewConfig::new(0)).unwrap();
    let mut p = Greedy;
    feed(&mut v, &w, 0, seed, false, all);
    v.reset_policy(&mut p);
    let own_report = |sysid: u8, m: &Message| !(sysid == 1 && matches!(m, Message::Tunnel(_)));
    let mut kinds = [0u32; 4];
    for t in 0..6 {
        feed(
            &mut v,
            &w,
            0,
            seed,
            true,
            if t == 0 { all } else { own_report },
        );
        let d = v.decide(&mut p).unwrap();
        kinds[d.kind as usize] += 1;
        let expect = match t {
            0 => DecisionKind::Policy,
            1..=3 => DecisionKind::Hold,
            _ => DecisionKind::Home,
        };
        assert_eq!(d.kind, expect, "slot {t}");
        if expect != DecisionKind::Policy {
            assert_eq!(d.action.schedule, None);
        }
        if expect == DecisionKind::Hold {
            assert_eq!(d.action.mv, Move::Hover);
        }
        if expect == DecisionKind::Home {
            let s = v.world().uav(0).unwrap();
            let depot = crate::grid::nearest_depot(11, 4, s.cell);
            let after = crate::grid::manhattan(d.target, depot);
            assert!(after < crate::grid::manhattan(s.cell, depot) || after == 0);
        }
        w.act_shielded(0, d.action).unwrap();
        w.end_slot();
    }
    let c = v.counters();
    assert_eq!((c.decisions, c.holds, c.homes), (1, 3, 2));
}

#[test]
fn lost_position_holds_and_lost_ages_never_grant() {
    let seed = 9;
    let (dep, mut w) = mission(seed);
    let mut v = FleetView::new(&dep, w.mode(), ViewConfig::new(0)).unwrap();
    let mut p = Greedy;
    feed(&mut v, &w, 0, seed, false, all);
    v.reset_policy(&mut p);
    // Own position lost: hold.
    let no_pos = |_: u8, m: &Message| !matches!(m, Message::LocalPositionNed(_));
    w.end_slot();
    feed(&mut v, &w, 0, seed, true, no_pos);
    assert_eq!(v.decide(&mut p).unwrap().kind, DecisionKind::Hold);
    // The base station's ages of this slot lost, only a bare turn arrives (a chunk with no
    // ages): GA, which grants wherever it can, gets its move but never a grant.
    w.end_slot();
    let no_bs = |sysid: u8, _: &Message| sysid != BASE_STATION_SYSID;
    let mut seq = Sequencer::new(BASE_STATION_SYSID, 1);
    let mut dropped = 0;
    for t in 0..20 {
        feed(&mut v, &w, 0, seed, false, no_bs);
        let bare = BaseStation {
            seed,
            slot: w.slot(),
            claimed: w.claimed(),
            turn: 0,
            clusters: w.n_clusters() as u8,
            first: 0,
            count: 0,
            ages: [0; payload::AGES_PER_CHUNK],
        };
        v.on_frame(&seq.frame(Message::Tunnel(bare.to_tunnel())));
        let d = v.decide(&mut p).unwrap();
        assert!(
            matches!(d.kind, DecisionKind::NoGrant | DecisionKind::Policy),
            "slot {t}: {:?}",
            d.kind
        );
        assert_eq!(d.action.schedule, None, "slot {t}");
        dropped += u32::from(d.kind == DecisionKind::NoGrant);
        w.act_shielded(0, d.action).unwrap();
        w.end_slot();
    }
    assert!(dropped > 0, "GA wanted to grant at least once in 20 slots");
    assert_eq!(v.counters().no_grant, dropped);
}

#[test]
fn duplicates_and_old_frames_change_nothing_and_no_turn_no_decision() {
    let seed = 2;
    let (dep, mut w) = mission(seed);
    let mut v = FleetView::new(&dep, w.mode(), ViewConfig::new(1)).unwrap();
    let mut p = Tour::new(25.0);
    feed(&mut v, &w, 1, seed, false, all);
    v.reset_policy(&mut p);
    // No turn: no decision.
    assert_eq!(v.decide(&mut p), None);
    // Slot 0's frames recorded, then the slot played.
    let mut old = heapless::Vec::<Message, 8>::new();
    telemetry_for(&w, 1, seed, true, v.tau_ms(), |_, m| {
        let _ = old.push(m.message());
    });
    let g = w.mask(0).fallback();
    w.act(0, g).unwrap();
    w.end_slot();
    feed(&mut v, &w, 1, seed, true, all);
    let d = v.decide(&mut p).unwrap();
    let before = v.world().clone();
    let ignored = v.counters().ignored;
    // The same turn again gives the same decision; slot 0's frames (reordered, late) change
    // nothing.
    feed(&mut v, &w, 1, seed, true, all);
    assert_eq!(v.decide(&mut p), Some(d));
    let mut seq = Sequencer::new(1, 1);
    for m in &old {
        let sysid = match m {
            Message::Tunnel(t) if t.payload[3] == payload::KIND_BASE_STATION => BASE_STATION_SYSID,
            Message::Tunnel(t) => t.payload[4 + 4] + 1,
            _ => 2,
        };
        let mut r = seq.frame(*m);
        r.sysid = sysid;
        v.on_frame(&r);
    }
    assert_eq!(v.decide(&mut p), None, "an old turn is no turn");
    assert_eq!(v.world().uavs(), before.uavs());
    assert_eq!(v.world().ages(), before.ages());
    assert!(v.counters().ignored >= ignored + old.len() as u32);
}

#[test]
fn malformed_telemetry_is_counted_not_applied() {
    let seed = 4;
    let (dep, w) = mission(seed);
    let mut v = FleetView::new(&dep, w.mode(), ViewConfig::new(0)).unwrap();
    feed(&mut v, &w, 0, seed, false, all);
    let before = v.world().clone();
    let mut seq = Sequencer::new(1, 1);
    // A report of UAV 1 from system 1, a cell off the grid, a position between cells.
    let mut r = UavReport {
        slot: 0,
        uav: 1,
        cell: [0, 0],
        battery: 5,
        status: UavStatus::Flying,
        acted: false,
    };
    v.on_frame(&seq.frame(Message::Tunnel(r.to_tunnel())));
    r.uav = 0;
    r.cell = [11, 0];
    v.on_frame(&seq.frame(Message::Tunnel(r.to_tunnel())));
    let p = LocalPositionNed {
        time_boot_ms: 0,
        x: 50.0,
        y: 0.0,
        z: -100.0,
        vx: 0.0,
        vy: 0.0,
        vz: 0.0,
    };
    v.on_frame(&seq.frame(Message::LocalPositionNed(p)));
    assert_eq!(v.counters().malformed, 3);
    assert_eq!(v.world().uavs(), before.uavs());
}

#[test]
fn bit_range_is_the_loop_over_its_bits() {
    for first in 0..70 {
        for n in 0..70 {
            let mut want = 0u64;
            for l in first..first + n {
                if l < 64 {
                    want |= 1 << l;
                }
            }
            assert_eq!(super::bit_range(first, n), want, "first {first} n {n}");
        }
    }
    assert_eq!(super::bit_range(usize::MAX, 3), 0);
}

/// A view fed undecoded frames (`Decoder::decode_raw`, `FleetView::on_raw`) ends as one fed
/// the decoded frames (`on_frame`): the same decisions, world and counters, over a mission
/// whose telemetry also carries frames to refuse (a malformed chunk and report, a payload
/// length beyond the field, a report from the wrong system, a message that is no telemetry),
/// each sent whole and cut short by zero-truncation.
#[test]
fn raw_frames_apply_as_decoded_ones() {
    let seed = 11;
    let (dep, mut w) = mission(seed);
    let mut decoded = FleetView::new(&dep, w.mode(), ViewConfig::new(0)).unwrap();
    let mut raw = decoded.clone();
    let (mut p1, mut p2) = (Tour::new(25.0), Tour::new(25.0));
    let mut seqs: [Sequencer; 256] = core::array::from_fn(|i| Sequencer::new(i as u8, 1));
    let (mut d1, mut d2) = (Decoder::new(), Decoder::new());
    let mut refused_raw = 0u32;
    let mut buf = [0u8; 300];
    let mut both = |msg: Message, sysid: u8, a: &mut FleetView, b: &mut FleetView| {
        let n = seqs[usize::from(sysid)].frame(msg).emit(&mut buf).unwrap();
        for f in d1.decode(&buf[..n]) {
            a.on_frame(&f.unwrap());
        }
        d2.decode_raw(&buf[..n], |f| {
            if b.on_raw(&f.unwrap()).is_err() {
                refused_raw += 1;
            }
        });
    };
    let mut slots = 0;
    while !w.is_done() && slots < 300 {
        let turn = w.slot() > 0;
        let u = 0;
        telemetry_for(&w, u, seed, turn, decoded.tau_ms(), |sysid, msg| {
            both(msg.message(), sysid, &mut decoded, &mut raw);
        });
        // Frames to refuse, after the good ones.
        let t = w.slot();
        let mut bad_bs = BaseStation {
            seed,
            slot: t,
            claimed: 0,
            turn: NO_TURN,
            clusters: w.n_clusters() as u8,
            first: 0,
            count: 3,
            ages: [7; payload::AGES_PER_CHUNK],
        }
        .to_tunnel();
        bad_bs.payload_length -= 1;
        both(
            Message::Tunnel(bad_bs),
            BASE_STATION_SYSID,
            &mut decoded,
            &mut raw,
        );
        let mut long = bad_bs;
        long.payload_length = 200;
        both(
            Message::Tunnel(long),
            BASE_STATION_SYSID,
            &mut decoded,
            &mut raw,
        );
        let report = UavReport {
            slot: t,
            uav: 1,
            cell: [0, 0],
            battery: 9,
            status: UavStatus::Flying,
            acted: false,
        };
        both(
            Message::Tunnel(report.to_tunnel()),
            1,
            &mut decoded,
            &mut raw,
        );
        both(
            Message::Heartbeat(crate::wire::Heartbeat::default()),
            2,
            &mut decoded,
            &mut raw,
        );
        if turn {
            let a = decoded.decide(&mut p1);
            assert_eq!(raw.decide(&mut p2), a, "slot {t}");
        } else {
            assert_eq!(decoded.reset_policy(&mut p1), raw.reset_policy(&mut p2));
        }
        assert_eq!(raw.world().uavs(), decoded.world().uavs(), "slot {t}");
        assert_eq!(raw.world().ages(), decoded.world().ages(), "slot {t}");
        let mask = w.mask(0);
        let a = mask.shield(Tour::new(25.0).decide(&w, 0, &mask));
        if w.needs_decision(0) {
            w.act_with_mask(0, a, &mask).unwrap();
        }
        let m1 = w.mask(1);
        if w.needs_decision(1) {
            w.act_with_mask(1, m1.fallback(), &m1).unwrap();
        }
        w.end_slot();
        slots += 1;
    }
    // The heartbeat is no telemetry: the raw view refuses it, the decoded one ignores it.
    let (a, b) = (decoded.counters(), raw.counters());
    assert_eq!((refused_raw, slots), (300, 300));
    assert_eq!(b.ignored + refused_raw, a.ignored);
    assert_eq!((b.applied, b.malformed), (a.applied, a.malformed));
    assert!(a.malformed >= 3 * slots, "{a:?}");
    assert!(a.applied > 3 * slots, "{a:?}");
}

/// `Telemetry::emit` (a `TUNNEL`'s payload written straight into the frame) writes the bytes
/// of `Sequencer::emit` of `Telemetry::message`, into a buffer that held other bytes before,
/// for every frame of a mission's announcements and turns: one base-station chunk (the
/// paper's 25 clusters) and two (more clusters than a chunk holds).
#[test]
fn telemetry_emit_is_emit_of_the_message() {
    for clusters in [25u8, crate::MAX_CLUSTERS.min(60) as u8] {
        let mut cfg = ScenarioConfig::paper();
        cfg.clusters = clusters;
        let dep = simple_deployment(cfg, 3);
        let mut w = World::new(&dep, EpisodeMode::Mission { slots: 120 }).unwrap();
        w.set_starts(Starts::Random);
        w.reset(11);
        let mut chunks = 0;
        while !w.is_done() {
            for u in 0..w.n_uavs() {
                for turn in [false, true] {
                    telemetry_for(&w, u, 11, turn, 4000, |sysid, msg| {
                        let (mut a, mut b) = (Sequencer::new(sysid, 1), Sequencer::new(sysid, 1));
                        let mut direct = [0x5Au8; 300];
                        let mut built = [0u8; 300];
                        let n = msg.emit(&mut a, &mut direct).unwrap();
                        let m = b.emit(&msg.message(), &mut built).unwrap();
                        assert_eq!(&direct[..n], &built[..m], "{msg:?}");
                        chunks += usize::from(matches!(msg, Telemetry::BaseStation(_)));
                    });
                }
                if w.needs_decision(u) {
                    let a = w.mask(u).fallback();
                    w.act(u, a).unwrap();
                }
            }
            w.end_slot();
        }
        let per = usize::from(clusters).div_ceil(payload::AGES_PER_CHUNK);
        assert!(
            chunks >= 120 * per,
            "{chunks} chunks for {clusters} clusters"
        );
    }
}
