//! (e) The flight-controller loop does not allocate: a counting global allocator (in this
//! test binary only) sees zero allocations in every slot after start-up, for every baseline.
#![cfg(feature = "host")]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use firmware_sim::fc::{start_mission, FlightController};
use firmware_sim::mission::{mission_world, MissionSpec};
use firmware_sim::{Baseline, BaselineKind};
use policy_core::rng::derive_seed;

thread_local! {
    /// Allocations made by this thread (the harness's other threads do not count).
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

struct Counting;

fn count() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: forwards every call unchanged to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn no_allocation_per_slot() {
    for file in [common::paper_scenario(), common::small_scenario()] {
        for kind in BaselineKind::ALL {
            let spec = MissionSpec {
                policy: kind,
                mission_slots: 1500,
                lambda: 25.0,
                seed: 11,
                episode: 0,
                starts: policy_core::Starts::Depots,
            };
            // Start-up may allocate (it does not, but it is not what is measured).
            let mut world = mission_world(&file.deployment, &spec).expect("world");
            let mut policy = Baseline::new(kind, spec.lambda, spec.seed);
            start_mission(&mut world, &mut policy, derive_seed(spec.seed, 0));
            let mut fc = FlightController::new(&world);
            let (mut bytes, mut check) = (0u64, 0u32);
            let mut sink = |b: &[u8]| {
                bytes += b.len() as u64;
                check = b
                    .iter()
                    .fold(check, |h, &x| h.rotate_left(5) ^ u32::from(x));
            };
            let mut slots = 0u32;
            while !world.is_done() {
                let before = allocations();
                fc.slot(&mut world, &mut policy, &mut sink);
                let after = allocations();
                assert_eq!(after, before, "{kind}: slot {slots} allocated");
                slots += 1;
            }
            let s = fc.summary();
            assert_eq!(slots, 1500);
            assert_eq!(s.slots, 1500);
            assert!(
                s.metrics.recharges.iter().sum::<u32>() > 0,
                "{kind}: no recharge"
            );
            assert_eq!(bytes, s.frames.bytes);
            assert_ne!(check, 0);
        }
    }
    // The counter works.
    let before = allocations();
    let v: Vec<u8> = Vec::with_capacity(10);
    assert!(allocations() > before);
    drop(v);
}
