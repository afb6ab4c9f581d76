//! Split missions: the flight controllers behind the wire, one per UAV, fed only MAVLink bytes.
//! Fault-free, decisions, frames and summary are the in-process mission's, for Tour, GA and the
//! int8 network; with a faulty link, a silent base station or a battery report that stops, no
//! UAV strands and no cluster is granted twice in a slot.
#![cfg(feature = "host")]

use std::collections::HashSet;
use std::path::PathBuf;

use firmware_sim::fc::MissionLog;
use firmware_sim::mission::{self, FlightOptions, MissionSpec};
use firmware_sim::plant::{self, LinkFaults, SplitOptions};
use firmware_sim::BaselineKind;
use host_trainer::scenario::ScenarioFile;
use policy_core::shield::Action;
use policy_core::Starts;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../host-trainer/tests/fixtures")
        .join(name)
}

fn scenario() -> ScenarioFile {
    ScenarioFile::load(&fixture("paper-seed1.json")).unwrap()
}

fn blob() -> &'static [u8] {
    Box::leak(
        std::fs::read(fixture("fixture-h32.bin"))
            .unwrap()
            .into_boxed_slice(),
    )
}

fn spec(policy: BaselineKind, slots: u32, episode: u64) -> MissionSpec {
    MissionSpec {
        policy,
        mission_slots: slots,
        lambda: 25.0,
        seed: 3,
        episode,
        starts: Starts::Random,
    }
}

/// Every applied action, and the grants per slot.
#[derive(Default)]
struct Actions {
    all: Vec<(u32, usize, Action, [u8; 2])>,
    double_grants: u32,
    grants: HashSet<(u32, u8)>,
}

impl MissionLog for Actions {
    fn action(&mut self, slot: u32, u: usize, action: Action, cell: [u8; 2]) {
        if let Some(l) = action.schedule {
            if !self.grants.insert((slot, l)) {
                self.double_grants += 1;
            }
        }
        self.all.push((slot, u, action, cell));
    }
}

#[test]
fn split_missions_equal_in_process_ones() {
    let file = scenario();
    let dep = &file.deployment;
    let opts = FlightOptions::default();
    let cases: [(&str, BaselineKind, Option<&'static [u8]>); 3] = [
        ("tour", BaselineKind::Tour, None),
        ("ga", BaselineKind::Ga, None),
        ("int8", BaselineKind::Tour, Some(blob())),
    ];
    for (name, kind, blob) in cases {
        let s = spec(kind, 400, 1);
        let (mut here, mut there) = (Vec::new(), Vec::new());
        let (mut log_here, mut log_there) = (Actions::default(), Actions::default());
        let mut policy = mission::mission_policy(dep, &s, blob).unwrap();
        let a = mission::fly_with(
            dep,
            &s,
            &mut policy,
            &opts,
            &mut |b: &[u8]| here.extend_from_slice(b),
            &mut log_here,
        )
        .unwrap();
        let b = plant::simulate_split_logged(
            dep,
            &s,
            blob,
            &opts,
            &SplitOptions::default(),
            &mut |b: &[u8]| there.extend_from_slice(b),
            &mut log_there,
        )
        .unwrap();
        assert_eq!(log_here.all, log_there.all, "{name}: decisions");
        assert!(
            here == there,
            "{name}: frames ({} and {} bytes)",
            here.len(),
            there.len()
        );
        assert_eq!(a, b.summary, "{name}: summary");
        assert!(
            a.metrics.recharges.iter().sum::<u32>() > 0,
            "{name}: the mission recharges"
        );
        assert_eq!(b.plant_overrides, 0, "{name}");
        assert_eq!(
            b.plant.missing + b.plant.refused_moves + b.plant.refused_grants,
            0,
            "{name}"
        );
        assert_eq!(
            b.plant.turns, b.views.decisions,
            "{name}: every turn decided with the policy"
        );
        assert_eq!(b.views.malformed + b.decoders.bad_frames, 0, "{name}");
        assert_eq!(b.link_down.dropped + b.link_up.dropped, 0);
        // A fault-free link delivers the frames as they are: every one is counted, and every
        // one reaches the view; each turn is answered by a set-point at least.
        assert_eq!(
            b.link_down.frames,
            u64::from(b.views.applied + b.views.ignored),
            "{name}: frames carried to the controllers"
        );
        assert!(b.link_down.bytes > 0 && b.link_up.bytes > 0, "{name}");
        assert!(
            b.link_up.frames >= u64::from(b.plant.turns),
            "{name}: answers carried back"
        );
    }
}

#[test]
fn faults_on_the_link_strand_nobody_and_grant_nothing_twice() {
    let file = scenario();
    let dep = &file.deployment;
    let opts = FlightOptions::default();
    let faults = [
        SplitOptions {
            link: LinkFaults {
                rate: 0.05,
                seed: 7,
            },
            ..SplitOptions::default()
        },
        SplitOptions {
            silent_base_station: Some((50, 120)),
            ..SplitOptions::default()
        },
        SplitOptions {
            battery_stops: Some((0, 30)),
            ..SplitOptions::default()
        },
    ];
    for (i, f) in faults.iter().enumerate() {
        for (name, kind, blob) in [
            ("tour", BaselineKind::Tour, None),
            ("int8", BaselineKind::Tour, Some(blob())),
        ] {
            let s = spec(kind, 400, 2);
            let mut log = Actions::default();
            let r =
                plant::simulate_split_logged(dep, &s, blob, &opts, f, &mut |_: &[u8]| {}, &mut log)
                    .unwrap();
            let what = format!("{name}, faults {i}");
            assert_eq!(r.summary.strandings, 0, "{what}");
            assert_eq!(log.double_grants, 0, "{what}");
            assert_eq!(r.summary.faults, 0, "{what}");
            assert_eq!(r.summary.slots, 400, "{what}");
            match i {
                0 => {
                    let l = &r.link_down;
                    assert!(
                        l.dropped > 0 && l.duplicated > 0 && l.reordered > 0 && l.corrupted > 0,
                        "{what}: {l:?}"
                    );
                    assert!(
                        r.decoders.bad_frames > 0,
                        "{what}: a corrupted frame fails its CRC"
                    );
                    assert!(
                        r.views.holds > 0,
                        "{what}: lost telemetry holds: {:?}",
                        r.views
                    );
                    assert!(r.plant.missing > 0, "{what}: lost answers are hovers");
                }
                1 => {
                    // 70 silent slots: every turn in them goes unanswered.
                    assert!(r.plant.missing >= 70, "{what}: {:?}", r.plant);
                }
                _ => {
                    let v = &r.views;
                    assert!(v.holds >= 3 && v.homes > 0, "{what}: {v:?}");
                }
            }
        }
    }
}

/// A controller outside the plant that records its link: UAV 0's in-process controller, fed
/// and answering through [`plant::ExternalController`].
struct Recording {
    fc: firmware_sim::remote::UavController<firmware_sim::baseline::Baseline>,
    down: std::rc::Rc<std::cell::RefCell<Vec<u8>>>,
    up: std::rc::Rc<std::cell::RefCell<Vec<u8>>>,
}

impl plant::ExternalController for Recording {
    fn exchange(&mut self, bytes: &[u8], _turn_slot: Option<u32>) -> Vec<u8> {
        self.down.borrow_mut().extend_from_slice(bytes);
        let mut answer = Vec::new();
        self.fc
            .on_bytes(bytes, &mut |b: &[u8]| answer.extend_from_slice(b));
        self.up.borrow_mut().extend_from_slice(&answer);
        answer
    }
}

/// On a link each sender numbers its frames without gaps (the plant's autopilots and base
/// station, per link), the base station is no autopilot, and the controller is the UAV's
/// companion computer (component 191) commanding its autopilot (component 1).
#[test]
fn each_link_numbers_its_frames_and_names_its_components() {
    use policy_core::wire::{consts, Decoder, Message};
    let file = scenario();
    let dep = &file.deployment;
    let s = spec(BaselineKind::Tour, 300, 0);
    let mut cfg = policy_core::fleet::ViewConfig::new(0);
    cfg.lambda = s.lambda;
    let (down, up) = Default::default();
    let rec = Recording {
        fc: firmware_sim::remote::UavController::new(
            dep,
            policy_core::EpisodeMode::Mission {
                slots: s.mission_slots,
            },
            cfg,
            firmware_sim::baseline::Baseline::new(BaselineKind::Tour, s.lambda, 0),
        )
        .unwrap(),
        down: std::rc::Rc::clone(&down),
        up: std::rc::Rc::clone(&up),
    };
    let report = plant::simulate_split_with(
        dep,
        &s,
        None,
        &FlightOptions::default(),
        &SplitOptions::default(),
        vec![(0, Box::new(rec))],
        &mut |_: &[u8]| {},
        &mut (),
    )
    .unwrap();
    assert_eq!(report.plant.missing, 0);
    let frames = |bytes: &[u8]| {
        let mut d = Decoder::new();
        d.decode(bytes).map(Result::unwrap).collect::<Vec<_>>()
    };
    let gaps = |fs: &[policy_core::wire::FrameRepr]| {
        let mut last = std::collections::HashMap::new();
        fs.iter()
            .filter(|f| {
                let prev = last.insert((f.sysid, f.compid), f.seq);
                prev.is_some_and(|p: u8| f.seq != p.wrapping_add(1))
            })
            .count()
    };
    let down = frames(&down.borrow());
    let up = frames(&up.borrow());
    assert!(
        down.len() > 1000 && up.len() > 300,
        "{} {}",
        down.len(),
        up.len()
    );
    assert_eq!(
        gaps(&down),
        0,
        "sequence gaps on the link to the controller"
    );
    assert_eq!(gaps(&up), 0, "sequence gaps on the link back");
    for f in &down {
        let comp = if f.sysid == policy_core::fleet::payload::BASE_STATION_SYSID {
            consts::MAV_COMP_ID_ONBOARD_COMPUTER
        } else {
            consts::MAV_COMP_ID_AUTOPILOT1
        };
        assert_eq!(f.compid, comp, "{f:?}");
    }
    for f in &up {
        assert_eq!(
            (f.sysid, f.compid),
            (1, consts::MAV_COMP_ID_ONBOARD_COMPUTER)
        );
        let target = match &f.msg {
            Message::CommandLong(c) => (c.target_system, c.target_component),
            Message::SetPositionTargetLocalNed(p) => (p.target_system, p.target_component),
            other => panic!("unexpected answer {other:?}"),
        };
        assert_eq!(target, (1, consts::MAV_COMP_ID_AUTOPILOT1));
    }
}
