//! Host decision latency of the paper-size network (57 -> 64,128,256,128,128 -> 130):
//! observation encoding + network + masked argmax per UAV decision, int8, 16x8 and f32 through
//! `policy_core::policy::QNetPolicy`, against burn's f32 forward of the same network (one row).
//!
//! `cargo bench -p host-trainer --bench decision` (a bench binary, not a timed test). The
//! weights are random (He-uniform): latency does not depend on what the network learned.

use std::hint::black_box;
use std::time::Instant;

#[cfg(feature = "burn")]
use burn::tensor::{Device, Tensor, TensorData};
#[cfg(feature = "burn")]
use host_trainer::dqn::QNet;
use host_trainer::quant::{quantise, random_mlp, write_f32_blob, QuantConfig, Scheme};
use host_trainer::scenario::{configure, generate, Overrides};
use policy_core::blob::Blob;
use policy_core::policy::{Policy, QNetPolicy};
use policy_core::{EpisodeMode, World, MAX_OBS};

fn time_per_call(mut f: impl FnMut(), calls: u32) -> f64 {
    for _ in 0..calls / 10 {
        f();
    }
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t = Instant::now();
        for _ in 0..calls {
            f();
        }
        best = best.min(t.elapsed().as_secs_f64() / f64::from(calls));
    }
    best
}

fn main() {
    let cfg = configure("paper", &Overrides::default()).expect("paper preset");
    let file = generate(cfg, "paper", 1, 2).expect("scenario");
    let dep = &file.deployment;
    let fp = dep.fingerprint();
    let dims = [57usize, 64, 128, 256, 128, 128, 130];
    let layers = random_mlp(&dims, 7);
    let mut world = World::new(dep, EpisodeMode::Paper).expect("world");
    world.reset(1);
    // Calibration observations from the world itself.
    let mut calib = Vec::new();
    let mut rw = policy_core::policy::RandomWalk::new(1);
    for ep in 0..20 {
        world.reset(ep);
        loop {
            let mut o = [0.0f32; MAX_OBS];
            let n = world.observe(0, &mut o);
            calib.push(o[..n].to_vec());
            if policy_core::policy::step_slot(&mut world, &mut rw).done {
                break;
            }
        }
    }
    let steps = host_trainer::export::input_steps(dep).expect("input steps");
    let blob_of = |scheme| {
        let cfg = QuantConfig {
            scheme,
            ..QuantConfig::default()
        };
        quantise(&fp, &layers, &calib, &steps, &cfg)
            .expect("quantise")
            .blob
    };
    let (int8, i16x8) = (blob_of(Scheme::Int8), blob_of(Scheme::Int16x8));
    let f32b = write_f32_blob(&fp, &layers).expect("f32 blob");
    let (bi, b16, bf) = (
        Blob::parse(&int8).expect("int8"),
        Blob::parse(&i16x8).expect("16x8"),
        Blob::parse(&f32b).expect("f32"),
    );
    let mut pi = QNetPolicy::new(*bi.network());
    let mut p16 = QNetPolicy::new(*b16.network());
    let mut pf = QNetPolicy::new(*bf.network());
    world.reset(3);
    let mask = world.mask(0);
    let n = 20_000;
    let t_int8 = time_per_call(
        || {
            black_box(pi.decide(black_box(&world), 0, &mask));
        },
        n,
    );
    let t_16x8 = time_per_call(
        || {
            black_box(p16.decide(black_box(&world), 0, &mask));
        },
        n,
    );
    let t_f32 = time_per_call(
        || {
            black_box(pf.decide(black_box(&world), 0, &mask));
        },
        n,
    );
    let mut obs = [0.0f32; MAX_OBS];
    let t_obs = time_per_call(
        || {
            black_box(world.observe(0, black_box(&mut obs)));
        },
        n,
    );

    #[cfg(feature = "burn")]
    let t_burn = {
        let device = Device::flex();
        let net = QNet::from_layers(&layers, &device).expect("burn net");
        let o = calib[0].clone();
        time_per_call(
            || {
                let x = Tensor::<2>::from_data(TensorData::new(o.clone(), [1, 57]), &device);
                let q: Vec<f32> = net.forward(x).into_data().try_into_vec().expect("q");
                black_box(q);
            },
            n / 4,
        )
    };
    println!("paper-size network, one UAV decision (best of 5 runs):");
    println!(
        "  observation encoding only         {:>8.2} us",
        t_obs * 1e6
    );
    println!(
        "  int8 decision (obs + net + argmax) {:>8.2} us",
        t_int8 * 1e6
    );
    println!(
        "  16x8 decision (obs + net + argmax) {:>8.2} us",
        t_16x8 * 1e6
    );
    println!(
        "  f32 decision (obs + net + argmax)  {:>8.2} us",
        t_f32 * 1e6
    );
    #[cfg(feature = "burn")]
    println!(
        "  burn f32 forward, 1 row (flex)     {:>8.2} us",
        t_burn * 1e6
    );
    #[cfg(not(feature = "burn"))]
    println!("  burn f32 forward, 1 row (flex)     not built (--features burn)");
    let params = layers.iter().map(|(w, b)| w.len() + b.len()).sum::<usize>();
    for (name, blob) in [("int8", &int8), ("16x8", &i16x8)] {
        println!(
            "  {name} blob {} bytes for {params} parameters ({:.3} bytes/parameter)",
            blob.len(),
            blob.len() as f64 / params as f64
        );
    }
}
