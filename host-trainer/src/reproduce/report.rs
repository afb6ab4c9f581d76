//! `results.md`: the report's tables and text, rendered from the run's results.

use super::*;

/// Everything a reproduction produced: what `results.json` holds and `results.md` renders.
#[derive(Clone, Debug, Serialize)]
pub struct Report<'a> {
    /// Always `reproduce`.
    pub command: &'static str,
    /// The command line that ran it.
    pub command_line: &'a [String],
    /// host-trainer's version.
    pub version: &'static str,
    /// `--quick`, default or `--full`.
    pub fidelity: Fidelity,
    /// The seed of the scenario, every training run and the evaluation episodes.
    pub seed: u64,
    /// Lambdas, budgets, episodes, jobs.
    pub plan: &'a Plan,
    /// The up-front estimate of the wall time (s).
    pub expected_s: f64,
    /// The scenario and its variants.
    pub scenarios: Vec<ScenarioEntry>,
    /// The DQN configuration of every run.
    pub dqn_config: &'a crate::dqn::DqnConfig,
    /// Each run's training budget.
    pub training_budget: RunBudget,
    /// How policies were evaluated.
    pub evaluation: EvaluationProtocol,
    /// Each training run.
    pub training: &'a [TrainRecord],
    /// Every policy's figures at every (deployment, variant, lambda).
    pub points: &'a [PointResult],
    /// The points pooled over the deployments: the figures the report leads with.
    pub pooled: &'a [PointResult],
    /// The integer export and its agreement with the float network.
    pub export: &'a ExportOutcome,
    /// The recharge missions.
    pub mission: &'a MissionResults,
    /// The other deployments' missions (each with its own flight policy; no rollout).
    pub mission_others: &'a [MissionResults],
    /// Every deployment's missions pooled (`None` with one deployment).
    pub mission_pooled: Option<&'a MissionResults>,
    /// Fig. 2's episode lengths.
    pub trajectories: &'a [TrajectoryStats],
    /// The paper's claims, checked.
    pub claims: &'a [Claim],
    /// Wall time of each step.
    pub timings_s: &'a Timings,
    /// The figure files.
    pub figures: [&'static str; 4],
    /// With `--pretrained`: where the policies came from (nothing was trained).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pretrained: Option<PretrainedSource>,
}

/// The pretrained folder a `--pretrained` report evaluated.
#[derive(Clone, Debug, Serialize)]
pub struct PretrainedSource {
    /// The folder.
    pub dir: String,
    /// The reproduction that trained the policies: its command line...
    pub trained_by: Vec<String>,
    /// ...and host-trainer version.
    pub trained_version: String,
}

/// One scenario of a reproduction.
#[derive(Clone, Debug, Serialize)]
pub struct ScenarioEntry {
    /// Deployment index (generator seed `seed + d`).
    pub deployment: u32,
    /// `U`.
    pub uavs: u8,
    /// `K`.
    pub devices: u16,
    /// Its file.
    pub file: String,
    /// Its hash (8 hex digits).
    pub scenario_hash: String,
    /// How it was generated.
    pub generator: host_common::scenario::Generator,
    /// Its configuration.
    pub config: policy_core::ScenarioConfig,
    /// `(L/U + 1)/2`.
    pub round_robin_age_bound: f64,
}

/// How the policies of a reproduction were evaluated.
#[derive(Clone, Debug, Serialize)]
pub struct EvaluationProtocol {
    /// Episode mode.
    pub mode: &'static str,
    /// Start distribution (`random` or `depots`).
    pub starts: &'static str,
    /// Test episodes per policy, lambda and deployment.
    pub episodes: u32,
    /// Deployments pooled.
    pub deployments: u32,
    /// Training seeds behind each DQN point (one run per deployment and lambda).
    pub training_seeds_per_point: u32,
    /// Base seed of the test stream.
    pub seed: u64,
    /// The training, validation and test streams.
    pub seed_streams: Value,
    /// How intervals and verdicts are computed.
    pub intervals: &'static str,
}

impl ScenarioEntry {
    pub(super) fn of(s: &Scenario) -> Self {
        let f = &s.file;
        ScenarioEntry {
            deployment: s.deployment,
            uavs: s.uavs,
            devices: s.devices,
            file: s.path.display().to_string(),
            scenario_hash: format!("{:08x}", f.scenario_hash),
            generator: f.generator.clone(),
            config: f.deployment.config,
            round_robin_age_bound: eval::rr_bound(&f.deployment),
        }
    }
}

fn pm(v: f64, h: f64, d: usize) -> String {
    host_common::result::pm(v, h, d)
}

pub(super) fn fmt_row(label: &str, r: &PolicyResult) -> String {
    format!(
        "| {label} | {} | {} | {} | {} | {:.3} |\n",
        pm(r.ergodic_age, r.ci95.ergodic_age, 3),
        pm(r.ergodic_power_mw, r.ci95.ergodic_power_mw, 4),
        pm(r.reward_per_episode, r.ci95.reward_per_episode, 1),
        pm(r.episode_len, r.ci95.episode_len, 1),
        r.energy_per_update_kj
    )
}

/// `age ± h / power ± h` of policy `pol` at point `p`, `-` without it.
fn age_power(p: &PointResult, pol: &str) -> String {
    p.get(pol).map_or("-".to_string(), |r| {
        format!(
            "{} / {}",
            pm(r.ergodic_age, r.ci95.ergodic_age, 3),
            pm(r.ergodic_power_mw, r.ci95.ergodic_power_mw, 4)
        )
    })
}

/// `dominates` / `tie` / ... of the DQN against `pol` at point `p`, with the age difference.
fn verdict_cell(p: &PointResult, pol: &str) -> String {
    p.verdict(pol).map_or("-".into(), |c| {
        format!(
            "{} (Δage {}, Δpower {})",
            c.verdict.word(),
            c.age.diff.show(3),
            c.power_mw.diff.show(4)
        )
    })
}

#[allow(clippy::too_many_arguments)]
pub(super) fn results_md(r: &Report<'_>) -> String {
    let mut s = String::new();
    md_scenario(r, &mut s);
    md_policies(r, &mut s);
    md_training(r, &mut s);
    md_integer_mission(r, &mut s);
    md_appendix(r, &mut s);
    s
}

/// The title, the run and the scenario.
fn md_scenario(r: &Report<'_>, s: &mut String) {
    let o_seed = r.seed;
    let plan = r.plan;
    let t = r.timings_s;
    let base = &r.scenarios[0];
    let c = &base.config;
    s.push_str("# Reproduction of Eldeeb et al., \"Multi-UAV Path Learning for Age and Power Optimization in IoT with UAV Battery Recharge\"\n\n");
    s.push_str(&format!(
        "Generated by `{}` ({} run, host-trainer {}). Seed {} for the scenario, every training run and the evaluation episodes. Total wall time {:.1} min (estimated up front: {:.0} min); {} training runs, {} at a time.\n\n",
        r.command_line.join(" "),
        plan.fidelity.name(),
        env!("CARGO_PKG_VERSION"),
        o_seed,
        t.total_s / 60.0,
        (r.expected_s / 60.0).ceil(),
        plan.runs(),
        plan.jobs
    ));
    if let Some(p) = &r.pretrained {
        s.push_str(&format!(
            "No training in this run: the {} DQNs are the pretrained policies in `{}` (see Training).\n\n",
            plan.runs(),
            p.dir
        ));
    }
    s.push_str("## Scenario\n\n");
    s.push_str(&format!(
        "`paper` preset (Table I): {}x{} cells of {} m, K = {} devices, U = {} UAVs, C = {}, L = {} clusters, {} depots, A_max = {}; scenario hash `{}` (`scenario.json`), clustering cost {:.0} m². Round-robin age bound (L/U + 1)/2 = {:.3}.\n\n",
        c.grid_n, c.grid_n, c.cell_m, c.devices, c.uavs, c.cluster_capacity, c.clusters, c.depots,
        c.age_max, base.scenario_hash, base.generator.clustering_cost_m2, base.round_robin_age_bound
    ));
    if r.scenarios.len() > 1 {
        s.push_str(
            "Deployments and variants (`scenario.json`, `scenarios/`):\n\n| deployment | generator seed | U | K | L | hash | RR bound |\n|---|---|---|---|---|---|---|\n",
        );
        for v in &r.scenarios {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | `{}` | {:.3} |\n",
                v.deployment,
                v.generator.seed,
                v.uavs,
                v.devices,
                v.config.clusters,
                v.scenario_hash,
                v.round_robin_age_bound
            ));
        }
        s.push('\n');
    }
    s.push_str(&format!(
        "Evaluation protocol: paper mode (an episode ends after the slot in which a UAV must recharge), {} test episodes per policy, λ and deployment from `{}` starts (each UAV's cell uniform among the cells from which its depot is reachable, its battery uniform between what the shield needs there and full, each cluster's age uniform in 1..A_max, all drawn from the episode's seed). Episode i of the test stream (base seed {}) starts every policy from the same state (common random numbers); training and the validation episodes that pick `best.ckpt` use their own, disjoint streams. Each figure is the mean over episodes of the episode's time average, then the mean over the {} deployments, with its 95 % interval ({}). A verdict \"dominates\" needs a paired t test significant at 5 % on one of age and power and no significant loss on the other; \"tie\" means no significant difference. Each DQN point rests on {} training run(s) (one per deployment, seed {}).\n\n",
        plan.eval_episodes,
        r.evaluation.starts,
        o_seed,
        plan.deployments,
        r.evaluation.intervals,
        plan.deployments,
        o_seed
    ));
}

/// The baselines and the DQN per lambda (pooled, then per deployment; and per variant).
fn md_policies(r: &Report<'_>, s: &mut String) {
    let plan = r.plan;
    let base_points: Vec<&PointResult> = r
        .pooled
        .iter()
        .filter(|p| (p.uavs, p.devices) == plan.variants[0])
        .collect();
    let at = |l: f32| base_points.iter().find(|p| p.lambda == l).copied();
    let row_policies = ["rw", "ga", "nn", "tour", "rollout", "dqn"];
    let header = "| policy | ergodic age (slots) | power (mW) | reward/episode | ep. length (slots) | kJ/update |\n|---|---|---|---|---|---|\n";
    if let Some(p) = at(plan.export_lambda) {
        s.push_str(&format!(
            "## Baselines and DQN at λ = {}, pooled over {} deployments\n\n{header}",
            plan.export_lambda, p.deployments
        ));
        for pol in row_policies {
            if let Some(r) = p.get(pol) {
                s.push_str(&fmt_row(&display_name(pol), r));
            }
        }
        s.push_str(&format!(
            "\nThe DQN against each baseline (paired over the same {} episodes): {}.\n\n",
            u64::from(plan.eval_episodes) * u64::from(p.deployments),
            p.verdicts
                .iter()
                .map(|c| format!(
                    "{}: **{}** (Δage {}, Δpower {} mW)",
                    display_name(&c.b),
                    c.verdict.word(),
                    c.age.diff.show(3),
                    c.power_mw.diff.show(4)
                ))
                .collect::<Vec<_>>()
                .join("; ")
        ));
    }
    s.push_str(&format!(
        "## DQN and baselines per λ (Fig. 3), pooled over {} deployments\n\nErgodic age (slots) / ergodic power (mW), each ± its 95 % half-width:\n\n| λ | DQN | GA | NN | RW | Tour | rollout |\n|---|---|---|---|---|---|---|\n",
        plan.deployments
    ));
    for p in &base_points {
        s.push_str(&format!("| {} |", p.lambda));
        for pol in ["dqn", "ga", "nn", "rw", "tour", "rollout"] {
            s.push_str(&format!(" {} |", age_power(p, pol)));
        }
        s.push('\n');
    }
    s.push_str("\nThe DQN's verdicts per λ (paired tests, pooled):\n\n| λ | vs GA | vs NN | vs RW | vs Tour | vs rollout |\n|---|---|---|---|---|---|\n");
    for p in &base_points {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            p.lambda,
            verdict_cell(p, "ga"),
            verdict_cell(p, "nn"),
            verdict_cell(p, "rw"),
            verdict_cell(p, "tour"),
            verdict_cell(p, "rollout")
        ));
    }
    s.push('\n');
    md_per_deployment(r, s);
    if plan.variants.len() > 1 {
        s.push_str("### Variants (Fig. 4), pooled\n\nErgodic age / power (mW) ± 95 % half-width per λ:\n\n| U | K | λ | DQN | GA | NN | Tour |\n|---|---|---|---|---|---|---|\n");
        for p in r.pooled {
            let f = |pol: &str| age_power(p, pol);
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} |\n",
                p.uavs,
                p.devices,
                p.lambda,
                f("dqn"),
                f("ga"),
                f("nn"),
                f("tour")
            ));
        }
        s.push('\n');
    }
}

/// Each deployment's DQN, GA, Tour and rollout at every lambda (with several deployments).
fn md_per_deployment(r: &Report<'_>, s: &mut String) {
    let plan = r.plan;
    if plan.deployments > 1 {
        s.push_str("### Per deployment\n\nErgodic age / power (mW) ± 95 % half-width over the deployment's episodes:\n\n| deployment | λ | DQN | GA | Tour | rollout | DQN vs Tour |\n|---|---|---|---|---|---|---|\n");
        for p in r
            .points
            .iter()
            .filter(|p| (p.uavs, p.devices) == plan.variants[0])
        {
            let f = |pol: &str| age_power(p, pol);
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} |\n",
                p.deployment.unwrap_or(0),
                p.lambda,
                f("dqn"),
                f("ga"),
                f("tour"),
                f("rollout"),
                p.verdict("tour").map_or("-", |c| c.verdict.word())
            ));
        }
        s.push('\n');
    }
}

/// The training runs.
fn md_training(r: &Report<'_>, s: &mut String) {
    let plan = r.plan;
    let training = r.training;
    // Training.
    s.push_str(&format!(
        "## Training\n\nOne DQN per deployment and λ with the `host-trainer train` defaults (native engine, Double DQN, Adam; hidden widths {}, the paper's are [64,128,256,128,128]), budget {} slots per run (safety cap {} min; a run the cap stops is marked and is a failure of the run, not a result), greedy evaluation every {} slots over {} validation episodes (their own seed stream, never a test episode) selects `best.ckpt` (score age + λ·power); the DQN rows above evaluate `best.ckpt` on the test episodes.{}\n\n| run | slots | episodes | learn steps | wall (min) | best validation score | at slot |\n|---|---|---|---|---|---|---|\n",
        serde_json::to_string(&r.dqn_config.hidden).unwrap_or_default(),
        plan.train_slots,
        plan.train_minutes_cap,
        plan.heldout_every,
        plan.heldout_episodes,
        if plan.dqn_overrides.is_empty() {
            String::new()
        } else {
            format!(" Overrides of the defaults for this budget (`dqn_overrides.json`): `{}`.", Value::Object(plan.dqn_overrides.clone()))
        }
    ));
    if let Some(t) = plan.flight_mission_slots {
        s.push_str(&format!(
            "The {} flight policies (`_m{t}`, trained on {t}-slot recharge missions) train for {} slots each (safety cap {} min){}.\n\n",
            plan.flight_runs(),
            plan.flight_train_slots,
            plan.flight_minutes_cap(),
            if plan.flight_dqn_overrides.is_empty() {
                ", with the trainer's DQN defaults".to_string()
            } else {
                format!(", overrides `{}` (`{FLIGHT_OVERRIDES_FILE}`)", Value::Object(plan.flight_dqn_overrides.clone()))
            }
        ));
    }
    if let Some(p) = &r.pretrained {
        s.push_str(&format!(
            "This run trained nothing: its policies are the pretrained ones in `{}`, trained by `{}` (host-trainer {}); the table shows how those runs went, their wall times on the machine that trained them.\n\n",
            p.dir,
            p.trained_by.join(" "),
            p.trained_version
        ));
    }
    let from_folder = r.pretrained.is_some();
    for r in training {
        let name = if from_folder {
            r.run_dir.clone()
        } else {
            let base = run_name(r.deployment, r.uavs, r.devices, r.lambda);
            match r.mission_slots {
                Some(t) => format!("runs/{base}_m{t}"),
                None => format!("runs/{base}"),
            }
        };
        match &r.outcome {
            Some(x) => s.push_str(&format!(
                "| `{name}` | {}{}{} | {} | {} | {:.2} | {} | {} |\n",
                x.slots,
                if r.stopped_by_cap { " (cap)" } else { "" },
                if r.reused { " (reused)" } else { "" },
                x.episodes,
                x.learn_steps,
                x.wall_s / 60.0,
                x.best_score.map_or("-".into(), |b| format!("{b:.4}")),
                x.best_slot.map_or("-".into(), |b| b.to_string())
            )),
            None => s.push_str(&format!("| `{name}` | ? | | | | | |\n")),
        }
    }
    s.push('\n');
}

/// The integer networks against float, and the recharge missions.
fn md_integer_mission(r: &Report<'_>, s: &mut String) {
    let o_seed = r.seed;
    let plan = r.plan;
    let ex = r.export;
    let mission = r.mission;
    // Integer vs float, both schemes.
    s.push_str(&format!(
        "## Integer network vs float (λ = {} policy)\n\n`{}`: {} bytes ({} parameters, {:.3} bytes/parameter), scheme {}, calibrated on {} observations of {} episodes (float policy, random legal action w.p. {}). Both schemes are measured on the same random-start test episodes (test stream of seed {}): {} paper-mode episodes and {} recharge missions of {} slots; the written blob is the first row. Each scheme is compared with its own grid (the f32 network of its own weights: what it rounds only the activations of) and with the trained weights. A near tie is a decision whose top-two float Q gap is below the integer network's error on that difference (99th percentile); regret is the float Q lost by the integer action.\n\n| scheme | vs f32 | episodes | decisions agree | near ties | agree outside near ties | regret mean / max | integer age | float age | integer power (mW) | float power (mW) |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
        plan.export_lambda,
        ex.blob_path.file_name().and_then(|f| f.to_str()).unwrap_or(""),
        ex.blob_len,
        ex.params,
        ex.blob_len as f64 / ex.params.max(1) as f64,
        ex.agreement.scheme,
        ex.report.calibration_len,
        plan.calib_episodes,
        export::DEFAULT_CALIB_EPSILON,
        o_seed,
        ex.agreement.test.episodes,
        ex.agreement.missions.episodes,
        ex.agreement.missions.mission_slots.unwrap_or(0),
    ));
    for a in std::iter::once(&ex.agreement).chain(&ex.others) {
        for (what, c) in [("paper", &a.test), ("missions", &a.missions)] {
            s.push_str(&format!(
                "| {} | {} | {what} | {:.2}% of {} | {:.2}% | {:.2}% | {:.1e} / {:.1e} | {} | {} | {} | {} |\n",
                a.scheme,
                a.against,
                100.0 * c.agreement,
                c.decisions,
                100.0 * c.near_tie_share,
                100.0 * c.decisive_agreement,
                c.mean_regret,
                c.max_regret,
                pm(c.int_age, c.ci95[1], 4),
                pm(c.float_age, c.ci95[0], 4),
                pm(c.int_power_mw, c.ci95[3], 5),
                pm(c.float_power_mw, c.ci95[2], 5),
            ));
        }
    }
    let m = &ex.agreement.missions;
    s.push_str(&format!(
        "\nIn missions the written blob's age differs from float by {:+.2}% (paired {}, {}), its power by {:+.2}% (paired {}, {}). On held-out perturbed trajectories (random legal action w.p. {}): {:.2}% of {} decisions agree.\n\n",
        100.0 * m.rel_delta_age,
        m.paired[0].diff.show(4),
        if m.paired[0].significant { "significant at 5 %" } else { "not significant" },
        100.0 * m.rel_delta_power,
        m.paired[1].diff.show(5),
        if m.paired[1].significant { "significant at 5 %" } else { "not significant" },
        export::PERTURBED_EPSILON,
        100.0 * ex.agreement.perturbed_agreement,
        ex.agreement.perturbed_decisions
    ));

    // Mission.
    s.push_str(&format!(
        "## Recharge missions of the flashed policy (firmware-sim equivalent)\n\n{} missions per policy on deployment 0, mission mode, T = {} slots, λ = {}, test episodes 0..{} (base seed {}, random starts): UAVs that run low are flown home by the shield, recharge and take off again; ages carry over. Mission i of the first row (the integer blob) is what `firmware-sim run --model {} --mission-slots {} --lambda {} --seed {} --episode i` reports (same world, policy and loop). Intervals are over missions.\n\n",
        mission.missions,
        mission.mission_slots,
        mission.lambda,
        mission.missions,
        mission.seed,
        ex.blob_path.file_name().and_then(|f| f.to_str()).unwrap_or(""),
        mission.mission_slots,
        mission.lambda,
        mission.seed
    ));
    if let Some(t) = r.plan.flight_mission_slots {
        s.push_str(&format!(
            "The flight policy of each deployment is trained on recharge missions of {t} slots for {} slots (`runs/d{{d}}_u{{U}}_k{{K}}_l{}_m{t}`), with the shield's reserve; *DQN paper-trained* is the same deployment's λ = {} policy of the paper figures, flown here as its f32 weights.\n\n",
            r.plan.flight_train_slots,
            experiment::lambda_tag(mission.lambda),
            mission.lambda
        ));
    }
    md_mission_table(mission, s);
    if let Some(pooled) = r.mission_pooled {
        s.push_str(&format!(
            "\n### Pooled over {} deployments\n\nEach deployment flies its own integer blob (`policy_l{}.bin` for deployment 0, `policy_l{}_d{{d}}.bin` for the others) on the same {} test missions; the mean of the deployments' means, stratified intervals, verdicts paired over all {} missions. The rollout reference flies deployment 0 only, so it is not pooled.\n\n| policy | ergodic age (slots) | power (mW) | age + λ·power | reward/mission | slots | kJ/update | recharges per UAV (all missions) |\n|---|---|---|---|---|---|---|---|\n",
            pooled.deployments,
            experiment::lambda_tag(pooled.lambda),
            experiment::lambda_tag(pooled.lambda),
            pooled.missions,
            pooled.missions * pooled.deployments
        ));
        md_mission_rows(pooled, s);
        for m in r.mission_others {
            s.push_str(&format!(
                "\n\nDeployment {}:\n\n| policy | ergodic age (slots) | power (mW) | age + λ·power | reward/mission | slots | kJ/update | recharges per UAV (all missions) |\n|---|---|---|---|---|---|---|---|\n",
                m.deployment.unwrap_or(0)
            ));
            md_mission_rows(m, s);
        }
    }
    s.push('\n');
}

/// A mission table's rows, then the integer blob against each other policy.
fn md_mission_rows(mission: &MissionResults, s: &mut String) {
    for r in &mission.results {
        let name = match r.policy.as_str() {
            p @ ("dqn-int8" | "dqn-16x8") => {
                format!("DQN {} (flight controller)", p.trim_start_matches("dqn-"))
            }
            "dqn-f32" => "DQN f32 blob".to_string(),
            "dqn-paper" => "DQN paper-trained (f32)".to_string(),
            p => display_name(p),
        };
        s.push_str(&format!(
            "| {name} | {} | {} | {:.3} | {} | {} | {:.3} | {:?} |\n",
            pm(r.ergodic_age, r.ci95.ergodic_age, 3),
            pm(r.ergodic_power_mw, r.ci95.ergodic_power_mw, 4),
            r.ergodic_age + f64::from(mission.lambda) * r.ergodic_power_mw,
            pm(r.reward_per_episode, r.ci95.reward_per_episode, 1),
            r.slots,
            r.energy_per_update_kj,
            r.recharges
        ));
    }
    s.push_str("\nThe flashed policy against each (paired over the same missions):\n\n| vs | Δage | Δpower (mW) | verdict |\n|---|---|---|---|\n");
    for c in &mission.comparisons {
        s.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            c.b,
            c.age.diff.show(3),
            c.power_mw.diff.show(4),
            c.verdict.word()
        ));
    }
}

/// Deployment 0's mission table (with the rollout reference).
fn md_mission_table(mission: &MissionResults, s: &mut String) {
    s.push_str("| policy | ergodic age (slots) | power (mW) | age + λ·power | reward/mission | slots | kJ/update | recharges per UAV (all missions) |\n|---|---|---|---|---|---|---|---|\n");
    md_mission_rows(mission, s);
}

/// The claims, the figures, the wall times and the configurations.
fn md_appendix(r: &Report<'_>, s: &mut String) {
    let plan = r.plan;
    let traj = r.trajectories;
    let claims = r.claims;
    let t = r.timings_s;
    let base = &r.scenarios[0];
    let c = &base.config;
    // Claims.
    s.push_str("## The paper's claims, checked\n\n| claim | ours | numbers |\n|---|---|---|\n");
    for c in claims {
        s.push_str(&format!(
            "| {} | **{}** | {} |\n",
            c.claim, c.verdict, c.evidence
        ));
    }
    s.push('\n');

    // Figures.
    s.push_str("## Figures\n\n");
    let captions = [
        format!(
            "Fig. 2: trajectories of NN, GA and the DQN (λ = {}, deployment 0) in one paper-mode episode from the paper's fixed start (depots, full batteries, ages 1). Episode lengths: {}.",
            plan.export_lambda,
            traj.iter().map(|t| format!("{} {} slots", t.policy, t.slots)).collect::<Vec<_>>().join(", ")
        ),
        "Fig. 3: accumulated reward, ergodic age and ergodic power vs λ, pooled over the deployments; error bars are 95 % intervals.".to_string(),
        "Fig. 4: achievable region of age and power, pooled over the deployments; the DQN over λ as a line, baselines as points, error bars are 95 % intervals on both axes.".to_string(),
        "Learning curves of deployment 0: reward, age and power per training episode (moving average).".to_string(),
    ];
    for (f, cap) in FIGURES.iter().zip(captions) {
        s.push_str(&format!("{cap}\n\n![{f}]({f})\n\n"));
    }

    // Times.
    s.push_str(&format!(
        "## Wall times\n\n| step | s |\n|---|---|\n| scenario | {:.1} |\n| baselines | {:.1} |\n| training ({} runs, {} at a time) | {:.1} |\n| DQN evaluation | {:.1} |\n| integer export + agreement | {:.1} |\n| missions | {:.1} |\n| figures + report | {:.1} |\n| **total** | **{:.1}** |\n\n",
        t.scenario_s, t.baselines_s, plan.runs(), plan.jobs, t.training_s, t.dqn_eval_s, t.export_s, t.mission_s, t.report_s, t.total_s
    ));

    // Configurations.
    s.push_str("## Configurations\n\n<details><summary>Scenario configuration (scenario.json)</summary>\n\n```json\n");
    s.push_str(&serde_json::to_string_pretty(&c).unwrap_or_default());
    s.push_str("\n```\n\n</details>\n\n<details><summary>DQN configuration of every run</summary>\n\n```json\n");
    s.push_str(&sorted_json(r.dqn_config));
    s.push_str("\n```\n\n</details>\n\n<details><summary>Plan</summary>\n\n```json\n");
    s.push_str(&sorted_json(r.plan));
    s.push_str("\n```\n\n</details>\n\nEverything above is also in `results.json`.\n");
}

/// Pretty JSON with every object's keys sorted, as in `results.json`.
fn sorted_json<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .and_then(|v| serde_json::to_string_pretty(&v))
        .unwrap_or_default()
}
