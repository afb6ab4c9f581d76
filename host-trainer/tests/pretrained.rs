//! The repository's `pretrained/` folder: every shipped file loads, binds to the deployment
//! the reproduction generates, and gives again the figures the folder ships. Each DQN point is
//! evaluated on the same 200 test episodes as in the report and must equal its shipped
//! ergodic age and power exactly (the same weights, code and episodes); so must the cheap
//! baselines and every deployment's flight policy in recharge missions. The rollout reference, the export's
//! agreement check and the figures are `reproduce --pretrained`'s (tests/reproduce.rs checks
//! that path end to end at test size).

use std::path::{Path, PathBuf};

use host_common::seeds::Stream;
use host_trainer::eval::{self, EvalSettings, PolicySpec};
use host_trainer::reproduce::pretrained::{Pretrained, FORMAT};
use host_trainer::scenario::{self, Overrides};
use policy_core::Starts;
use serde_json::Value;

fn folder() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../pretrained")
}

fn shipped_results() -> Value {
    let text = std::fs::read_to_string(folder().join("results.json")).expect("results.json");
    serde_json::from_str(&text).expect("results.json parses")
}

fn result_of(
    dep: &policy_core::Deployment,
    spec: &PolicySpec,
    lambda: f32,
    episodes: u32,
    mission_slots: Option<u32>,
    seed: u64,
) -> host_common::result::PolicyResult {
    let s = EvalSettings {
        episodes,
        lambda,
        mission_slots,
        seed,
        starts: Starts::Random,
        stream: Stream::Test,
    };
    let mut p = eval::make_policy(spec, dep, lambda, seed).expect("policy loads");
    eval::evaluate(dep, p.as_mut(), spec.name(), &s, || {}).expect("evaluation")
}

/// Bytes of the files under `dir`, its subfolders included.
fn tree_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            let meta = e.metadata().unwrap();
            if meta.is_dir() {
                tree_bytes(&e.path())
            } else {
                meta.len()
            }
        })
        .sum()
}

fn close(a: f64, b: &Value, what: &str) {
    let b = b
        .as_f64()
        .unwrap_or_else(|| panic!("{what}: not a number in results.json"));
    // The same arithmetic on the same episodes: equal up to the JSON round trip.
    assert!(
        (a - b).abs() <= 1e-12 * b.abs().max(1.0),
        "{what}: {a} here, {b} shipped"
    );
}

/// `r`'s ergodic age and power against the shipped object `w` (its `ergodic_age` and
/// `ergodic_power_mw`), each with [`close`].
fn close_result(r: &host_common::result::PolicyResult, w: &Value, what: &str) {
    close(r.ergodic_age, &w["ergodic_age"], &format!("{what} age"));
    close(
        r.ergodic_power_mw,
        &w["ergodic_power_mw"],
        &format!("{what} power"),
    );
}

#[test]
fn shipped_policies_reproduce_the_shipped_figures() {
    let p = Pretrained::load(&folder()).expect("the pretrained folder loads");
    let m = &p.manifest;
    assert_eq!(m.format, FORMAT);
    let doc = shipped_results();
    let plan = &m.reproduction.plan;
    assert_eq!(
        &doc["plan"], plan,
        "manifest and results.json of one reproduction"
    );
    let seed = m.reproduction.seed;
    let lambdas: Vec<f32> = serde_json::from_value(plan["lambdas"].clone()).unwrap();
    let deployments = plan["deployments"].as_u64().unwrap() as u32;
    let episodes = plan["eval_episodes"].as_u64().unwrap() as u32;
    let flight_slots = plan["flight_mission_slots"].as_u64().map(|t| t as u32);
    let flights = if flight_slots.is_some() {
        deployments as usize
    } else {
        0
    };
    assert_eq!(
        m.policies.len(),
        lambdas.len() * deployments as usize + flights
    );

    // Size: what a clone carries (the default reproduction's files, then the extra folders).
    let bytes = tree_bytes(&folder());
    assert!(bytes <= 20_000_000, "pretrained/ holds {bytes} bytes");

    let points = doc["points"].as_array().unwrap();
    let cfg = scenario::configure("paper", &Overrides::default()).unwrap();
    for d in 0..deployments {
        let file = scenario::generate(cfg, "paper", seed + u64::from(d), 8).unwrap();
        let dep = &file.deployment;
        let hash = format!("{:08x}", dep.scenario_hash());
        for &lambda in &lambdas {
            let e = m
                .policies
                .iter()
                .find(|e| e.deployment == d && e.lambda == lambda && e.mission_slots.is_none())
                .unwrap_or_else(|| panic!("no policy for d{d} λ {lambda}"));
            assert_eq!(e.scenario_hash, hash, "{}", e.name);
            assert!(e.name.starts_with(&format!("d{d}_l")), "{}", e.name);
            assert!(
                !e.training.stopped_by_cap,
                "{} was stopped by the cap",
                e.name
            );
            // The integer blob as the flight controller loads it.
            let bytes = std::fs::read(folder().join(&e.blob)).unwrap();
            policy_core::policy::QNetPolicy::from_blob(&bytes, dep)
                .unwrap_or_else(|err| panic!("{}: {err}", e.blob));
            let point = points
                .iter()
                .find(|q| q["deployment"] == d && q["lambda"].as_f64() == Some(f64::from(lambda)))
                .unwrap_or_else(|| panic!("results.json has no point d{d} λ {lambda}"));
            assert_eq!(point["scenario_hash"], hash.as_str());
            let r = result_of(
                dep,
                &PolicySpec::Dqn(folder().join(&e.weights)),
                lambda,
                episodes,
                None,
                seed,
            );
            close_result(&r, &point["dqn"], &format!("{} DQN", e.name));
            if lambda == lambdas[0] || d == 0 {
                for (spec, name) in [(PolicySpec::Tour, "tour"), (PolicySpec::Ga, "ga")] {
                    let b = point["baselines"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .find(|b| b["policy"] == name)
                        .unwrap();
                    let r = result_of(dep, &spec, lambda, episodes, None, seed);
                    close_result(&r, b, &format!("{} {name}", e.name));
                }
            }
        }
        // Each deployment's flight policy in recharge missions, as firmware-sim flies its
        // blob (deployment 0's in `mission`, the others' in `mission_others`).
        {
            let lambda = plan["export_lambda"].as_f64().unwrap() as f32;
            let e = m
                .policies
                .iter()
                .find(|e| {
                    e.deployment == d && e.lambda == lambda && e.mission_slots == flight_slots
                })
                .unwrap_or_else(|| panic!("no flight policy for d{d}"));
            if let Some(t) = flight_slots {
                assert!(e.name.ends_with(&format!("_m{t}")), "{}", e.name);
                assert_eq!(e.scenario_hash, hash, "{}", e.name);
            }
            let missions = if d == 0 {
                &doc["mission"]
            } else {
                &doc["mission_others"][d as usize - 1]
            };
            assert_eq!(missions["deployment"], d);
            let first = &missions["results"][0];
            assert!(first["policy"].as_str().unwrap().starts_with("dqn-"));
            let r = result_of(
                dep,
                &PolicySpec::Blob(folder().join(&e.blob)),
                lambda,
                missions["missions"].as_u64().unwrap() as u32,
                Some(missions["mission_slots"].as_u64().unwrap() as u32),
                seed,
            );
            close_result(&r, first, "mission of the blob");
        }
    }
}

/// `pretrained/flight-l7.5/`: see [`check_policy_folder`].
#[test]
fn flight_policies_at_lambda_7_5_fly_their_shipped_missions() {
    check_policy_folder(
        "flight-l7.5",
        "d{d}_l7.5_m200.bin",
        "missions.json",
        &["tour", "ga", "nn", "rw"],
        Some("blob:d{d}_l25_m200.bin"),
    );
}

/// `pretrained/flight-l5/` (the λ = 7.5 policies beside them): see [`check_policy_folder`].
#[test]
fn flight_policies_at_lambda_5_fly_their_shipped_missions() {
    check_policy_folder(
        "flight-l5",
        "d{d}_l5_m200.bin",
        "missions.json",
        &["tour", "ga", "nn", "rw"],
        Some("blob:flight-l7.5/d{d}_l7.5_m200.bin"),
    );
}

/// `pretrained/flight-l1000/`: see [`check_policy_folder`].
#[test]
fn flight_policies_at_lambda_1000_fly_their_shipped_missions() {
    check_policy_folder(
        "flight-l1000",
        "d{d}_l1000_m200.bin",
        "missions.json",
        &["nn", "tour", "ga", "rw"],
        None,
    );
}

/// `pretrained/paper-l10/` (paper episodes, the reproduction's `d{d}_l10` beside it): see
/// [`check_policy_folder`].
#[test]
fn paper_policies_at_lambda_10_give_their_shipped_episodes() {
    check_policy_folder(
        "paper-l10",
        "d{d}_l10.bin",
        "episodes.json",
        &["tour", "ga", "nn", "rw"],
        Some("dqn:d{d}_l10.f32.bin"),
    );
}

/// A folder of policies beside the reproduction's (`pretrained/NAME/`, blobs `blob`, one per
/// deployment through `{d}`): each blob binds to its own deployment only, and running the
/// folder's evaluation (`eval_file`: paper episodes or missions, as its settings say) again
/// (each deployment's own blobs, then `other`, another shipped policy as
/// `KIND:FILE` under `pretrained/`, if any, then the baselines) gives every policy's age and
/// power per deployment and pooled, and every comparison's mean differences, half-widths and
/// verdict, per deployment and pooled.
fn check_policy_folder(
    name: &str,
    blob: &str,
    eval_file: &str,
    baselines: &[&str],
    other: Option<&str>,
) {
    let dir = folder().join(name);
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join(eval_file)).unwrap()).unwrap();
    let set = &doc["settings"];
    assert_eq!(
        (&set["starts"], &set["stream"]),
        (&Value::from("random"), &Value::from("test")),
        "{name}: random starts of the test stream"
    );
    let mode = if set["mission_slots"].is_null() {
        "paper"
    } else {
        "mission"
    };
    assert_eq!(doc["mode"], mode, "{name}: mode and mission length");
    let seed = set["seed"].as_u64().unwrap();
    let s = EvalSettings {
        episodes: set["episodes"].as_u64().unwrap() as u32,
        lambda: set["lambda"].as_f64().unwrap() as f32,
        mission_slots: set["mission_slots"].as_u64().map(|n| n as u32),
        seed,
        starts: Starts::Random,
        stream: Stream::Test,
    };
    let cfg = scenario::configure("paper", &Overrides::default()).unwrap();
    let files: Vec<_> = (0..3u64)
        .map(|d| scenario::generate(cfg, "paper", 1 + d, 8).unwrap())
        .collect();
    let deps: Vec<&policy_core::Deployment> = files.iter().map(|f| &f.deployment).collect();
    for (d, dep) in deps.iter().enumerate() {
        let file = blob.replace(eval::DEPLOYMENT_PLACEHOLDER, &d.to_string());
        let bytes = std::fs::read(dir.join(file)).unwrap();
        policy_core::policy::QNetPolicy::from_blob(&bytes, dep)
            .unwrap_or_else(|e| panic!("d{d}: {e}"));
        for (o, other) in deps.iter().enumerate().filter(|&(o, _)| o != d) {
            assert!(
                policy_core::policy::QNetPolicy::from_blob(&bytes, other).is_err(),
                "d{d}'s blob loads on deployment {o}"
            );
        }
    }
    let mut list = vec![format!("blob:{}", dir.join(blob).display())];
    list.extend(other.map(|o| {
        let (kind, file) = o.split_once(':').unwrap();
        format!("{kind}:{}", folder().join(file).display())
    }));
    list.extend(baselines.iter().map(|b| b.to_string()));
    let specs = eval::parse_policies(&list.join(",")).unwrap();
    let multi = eval::evaluate_deployments(&deps, &specs, &s, true).unwrap();
    let shipped = doc["deployments"].as_array().unwrap();
    assert_eq!(shipped.len(), deps.len());
    for (d, (row, want)) in multi.per_deployment.iter().zip(shipped).enumerate() {
        let hash = format!("{:08x}", deps[d].scenario_hash());
        assert_eq!(want["scenario_hash"], hash.as_str());
        let want = want["results"].as_array().unwrap();
        assert_eq!(row.len(), want.len(), "d{d}: policies");
        for (r, w) in row.iter().zip(want) {
            same_policy(&r.policy, &w["policy"], &format!("d{d}"));
            close_result(r, w, &format!("d{d} {}", r.policy));
        }
        let cmp = host_common::result::Comparison::all_pairs(row).unwrap();
        check_comparisons(&cmp, &shipped[d]["comparisons"], &format!("d{d}"));
    }
    let pooled = &doc["pooled"];
    let want = pooled["results"].as_array().unwrap();
    assert_eq!(multi.pooled.len(), want.len(), "pooled policies");
    for (r, w) in multi.pooled.iter().zip(want) {
        same_policy(&r.policy, &w["policy"], "pooled");
        close_result(r, w, &format!("pooled {}", r.policy));
    }
    let cmp = host_common::result::Comparison::all_pairs(&multi.pooled).unwrap();
    check_comparisons(&cmp, &pooled["comparisons"], "pooled");
}

/// Whether our policy name `ours` and the shipped one name the same policy: the shipped JSON
/// names files relative to the repository, so the file names are compared.
fn same_policy(ours: &str, shipped: &Value, what: &str) {
    let tail = |n: &str| n.rsplit('/').next().unwrap_or(n).to_string();
    assert_eq!(
        tail(ours),
        tail(shipped.as_str().unwrap()),
        "{what}: policy order"
    );
}

/// Paired comparisons against a shipped list of them: the same pairs in the same order, the
/// mean differences and their half-widths, and the verdicts.
fn check_comparisons(cmp: &[host_common::result::Comparison], want: &Value, what: &str) {
    let want = want.as_array().unwrap();
    assert_eq!(cmp.len(), want.len(), "{what}: comparisons");
    for (c, w) in cmp.iter().zip(want) {
        same_policy(&c.a, &w["a"], what);
        same_policy(&c.b, &w["b"], what);
        let what = format!("{what} {} vs {}", c.a, c.b);
        close(c.age.diff.mean, &w["age"]["diff"]["mean"], &what);
        close(c.age.diff.ci95, &w["age"]["diff"]["ci95"], &what);
        close(c.power_mw.diff.mean, &w["power_mw"]["diff"]["mean"], &what);
        close(c.power_mw.diff.ci95, &w["power_mw"]["diff"]["ci95"], &what);
        assert_eq!(
            serde_json::to_value(c.verdict).unwrap(),
            w["verdict"],
            "{what}"
        );
    }
}
