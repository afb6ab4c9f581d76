//! The training runs of a reproduction (in parallel, with the progress display, reused
//! when finished) and the evaluations of every policy.

use super::*;
use crate::rows::{self, EvalRow, MetricsRow};
use crate::training::EVAL_HEADER;

/// Evaluates `specs` on `dep` at `lambda` with the plan's episodes, with a progress bar.
pub(super) fn evaluate_specs(
    ctx: &Ctx<'_>,
    dep: &Deployment,
    specs: &[PolicySpec],
    settings: &EvalSettings,
    prefix: &str,
) -> Result<Vec<PolicyResult>> {
    let bar = ctx.eval_bar(u64::from(settings.episodes) * specs.len() as u64, prefix);
    let mut out = Vec::new();
    for spec in specs {
        let mut p = eval::make_policy(spec, dep, settings.lambda, settings.seed)?;
        let mut r = eval::evaluate(dep, p.as_mut(), spec.name(), settings, || bar.inc(1))?;
        if matches!(spec, PolicySpec::Dqn(_)) {
            r.policy = "dqn".into();
        }
        out.push(r);
    }
    bar.finish_and_clear();
    Ok(out)
}

/// Runs the training jobs, `plan.jobs` at a time, with one progress bar per running job.
pub(super) fn train_all(
    ctx: &Ctx<'_>,
    jobs: &[Job],
    template: &TrainOptions,
) -> Result<Vec<TrainRecord>> {
    let plan = ctx.plan;
    let next = AtomicUsize::new(0);
    let done = AtomicBool::new(false);
    let active: Mutex<Vec<(ProgressBar, PathBuf, f32)>> = Mutex::new(Vec::new());
    let results: Mutex<Vec<Option<Result<TrainRecord>>>> =
        Mutex::new((0..jobs.len()).map(|_| None).collect());
    let finished = AtomicUsize::new(0);
    let overall = ctx
        .mp
        .add(ProgressBar::new(jobs.len() as u64 * plan.train_slots));
    overall.set_style(style(
        "  training {msg:<13} [{bar:30}] {percent:>3}% {elapsed_precise} eta {eta}",
    ));
    overall.set_message(format!("0/{} runs", jobs.len()));
    std::thread::scope(|s| {
        // The poller: progress of every running job from the tail of its metrics.csv.
        s.spawn(|| {
            while !done.load(Ordering::SeqCst) {
                let mut total = finished.load(Ordering::SeqCst) as u64 * plan.train_slots;
                if let Ok(a) = active.lock() {
                    for (bar, dir, lambda) in a.iter() {
                        if let Some(v) = rows::last_row::<MetricsRow>(&dir.join("metrics.csv")) {
                            let slot = v.global_slot;
                            bar.set_position(slot.min(plan.train_slots));
                            total += slot.min(plan.train_slots);
                            bar.set_message(format!(
                                "λ={lambda:<5} ep {:>5} reward {:>8.1} age {:>6.2} power {:.4} mW eps {:.2}",
                                v.episode, v.reward, v.age, v.power, v.epsilon
                            ));
                        }
                    }
                }
                overall.set_position(total);
                std::thread::sleep(Duration::from_millis(300));
            }
        });
        let workers: Vec<_> = (0..plan.jobs)
            .map(|_| {
                s.spawn(|| loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(job) = jobs.get(i) else { break };
                    let r = train_one(ctx, job, template, &active);
                    finished.fetch_add(1, Ordering::SeqCst);
                    overall.set_message(format!(
                        "{}/{} runs",
                        finished.load(Ordering::SeqCst),
                        jobs.len()
                    ));
                    if let Ok(mut v) = results.lock() {
                        v[i] = Some(r);
                    }
                })
            })
            .collect();
        for w in workers {
            let _ = w.join();
        }
        done.store(true, Ordering::SeqCst);
    });
    overall.finish_and_clear();
    let mut out = Vec::new();
    for r in results
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a training thread panicked"))?
    {
        match r {
            Some(r) => out.push(r?),
            None => bail!("a training job did not run"),
        }
    }
    Ok(out)
}

pub(super) fn train_one(
    ctx: &Ctx<'_>,
    job: &Job,
    template: &TrainOptions,
    active: &Mutex<Vec<(ProgressBar, PathBuf, f32)>>,
) -> Result<TrainRecord> {
    let plan = ctx.plan;
    let name = run_name(job.uavs, job.devices, job.lambda);
    let record = |outcome: Option<RunOutcome>, reused: bool| {
        let stopped_by_cap = outcome.as_ref().is_some_and(|r| r.slots < plan.train_slots);
        TrainRecord {
            uavs: job.uavs,
            devices: job.devices,
            lambda: job.lambda,
            run_dir: job.run_dir.display().to_string(),
            reused,
            outcome,
            stopped_by_cap,
        }
    };
    if ctx.o.reuse && job.run_dir.join("best.ckpt").is_file() {
        ctx.log(format!("  reusing {}", job.run_dir.display()));
        return Ok(record(outcome_of_run_dir(&job.run_dir), true));
    }
    if job.run_dir.exists() {
        std::fs::remove_dir_all(&job.run_dir)
            .with_context(|| format!("cannot clear {}", job.run_dir.display()))?;
    }
    let bar = ctx.mp.add(ProgressBar::new(plan.train_slots));
    bar.set_style(style(
        "  {prefix:<16} [{bar:24}] {pos:>7}/{len} slots | {msg}",
    ));
    bar.set_prefix(name.clone());
    if let Ok(mut a) = active.lock() {
        a.push((bar.clone(), job.run_dir.clone(), job.lambda));
    }
    let opts = TrainOptions {
        scenario: job.scenario.clone(),
        lambda: job.lambda,
        out: job.run_dir.clone(),
        ..template.clone()
    };
    let r = training::run(&opts).with_context(|| format!("training {}", job.run_dir.display()));
    if let Ok(mut a) = active.lock() {
        a.retain(|(_, d, _)| d != &job.run_dir);
    }
    bar.finish_and_clear();
    let r = r?;
    ctx.log(format!(
        "  trained {name}: {} slots, {} episodes in {:.1} min; best held-out age + λ·power {}",
        r.slots,
        r.episodes,
        r.wall_s / 60.0,
        r.best_score.map_or("-".into(), |b| format!("{b:.3}"))
    ));
    Ok(record(Some(r), false))
}

/// What a finished run folder says about its training (from `metrics.csv` and `eval.csv`).
pub(super) fn outcome_of_run_dir(dir: &Path) -> Option<RunOutcome> {
    let last: MetricsRow = rows::last_row(&dir.join("metrics.csv"))?;
    let evals: Vec<EvalRow> = rows::read_all(&dir.join("eval.csv"), EVAL_HEADER).ok()?;
    let best = evals.iter().rev().find(|r| r.best == 1);
    Some(RunOutcome {
        run_dir: dir.to_path_buf(),
        episodes: last.episode + 1,
        slots: last.global_slot,
        learn_steps: last.learn_steps,
        wall_s: last.wall_s,
        best_score: best.map(|b| b.score),
        best_slot: best.map(|b| b.global_slot),
        last_eval: None,
    })
}
