//! Evaluation curves: each training method's deterministic policy evaluated at its snapshots
//! (`eval.snapshots` in a sweep spec, one every `snapshot_every` iterations), over seeds. These
//! are the curves the field reports (return and cost of the evaluated policy against env steps),
//! as opposed to the training episodes' curves, which a stochastic policy (and, trained through
//! the shield, the filter) produced.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::execute::{EvalResult, JobResult};
use crate::error::Result;
use crate::stats::{Interval, iqm, stratified_bootstrap};

/// One training method's evaluation curve on one task.
#[derive(Debug, Clone, Serialize)]
pub struct EvalCurve {
    /// Task CLI name.
    pub task: String,
    /// The training method with its backend, budget and config (as the training curves' legend).
    pub label: String,
    /// The seeds whose snapshots make the curve.
    pub seeds: Vec<u64>,
    /// The snapshots' env steps (those every seed has).
    pub env_steps: Vec<u64>,
    /// Per snapshot: the interquartile mean over seeds of each seed's mean evaluation return,
    /// with a 95 % stratified-bootstrap interval (the IQM, as the field reports few-seed curves:
    /// it drops the best and the worst ⌊n/4⌋ seeds, so with fewer than 4 it is the mean).
    pub episode_return: Vec<Interval>,
    /// Per snapshot: the same for the evaluation cost.
    pub episode_cost: Vec<Interval>,
    /// Per snapshot: the costliest evaluation episode of any seed (the per-episode constraint).
    pub max_episode_cost: Vec<f64>,
}

/// The label that groups runs of one training (the seed aside).
pub fn training_label(r: &JobResult) -> String {
    let config = if r.job.config.is_empty() {
        String::new()
    } else {
        format!(
            ", {}",
            serde_json::to_string(&r.job.config).expect("serialises")
        )
    };
    format!(
        "{} ({}, {:.0e} steps{config})",
        r.job.method.label(),
        r.job.backend,
        r.job.steps as f64
    )
}

/// The runs of each training per task, one per seed (jobs that differ only in their
/// evaluations share their training).
pub fn trainings(results: &[JobResult]) -> BTreeMap<String, BTreeMap<String, Vec<&JobResult>>> {
    let mut by_task: BTreeMap<String, BTreeMap<String, Vec<&JobResult>>> = BTreeMap::new();
    for r in results {
        let runs = by_task
            .entry(r.job.task.clone())
            .or_default()
            .entry(training_label(r))
            .or_default();
        if !runs.iter().any(|o| o.job.seed == r.job.seed) {
            runs.push(r);
        }
    }
    by_task
}

/// The evaluation curve of every training whose runs have snapshot evaluations, at the
/// snapshots all its seeds have: the policy alone and, trained through the shield, each of its
/// deployment filters (labelled `<training> + <filter>`).
pub fn eval_curves(results: &[JobResult]) -> Vec<EvalCurve> {
    let mut curves = Vec::new();
    for (task, methods) in trainings(results) {
        for (label, runs) in methods {
            let runs: Vec<&JobResult> = runs
                .into_iter()
                .filter(|r| !r.snapshot_evals.is_empty())
                .collect();
            let Some(first) = runs.first() else {
                continue;
            };
            let steps: Vec<u64> = first
                .snapshot_evals
                .iter()
                .map(|s| s.env_steps)
                .filter(|&n| {
                    runs.iter()
                        .all(|r| r.snapshot_evals.iter().any(|s| s.env_steps == n))
                })
                .collect();
            curves.push(curve(&task, label.clone(), &runs, &steps, None));
            // The filters every run evaluated its snapshots under, by their place in the job.
            let filters: Vec<String> = first
                .job
                .evals
                .iter()
                .filter(|m| m.mpc != super::spec::EvalKind::Off)
                .map(|m| m.label())
                .collect();
            for (k, filter) in filters.iter().enumerate() {
                let every = runs.iter().all(|r| {
                    steps
                        .iter()
                        .all(|&n| snapshot(r, n).filtered.get(k).is_some())
                });
                if every {
                    curves.push(curve(
                        &task,
                        format!("{label} + {filter}"),
                        &runs,
                        &steps,
                        Some(k),
                    ));
                }
            }
        }
    }
    curves
}

/// One curve over `runs` at `steps`: the policy alone (`filter` `None`) or under the job's
/// `k`-th filter evaluation.
fn curve(
    task: &str,
    label: String,
    runs: &[&JobResult],
    steps: &[u64],
    filter: Option<usize>,
) -> EvalCurve {
    fn pick(r: &JobResult, n: u64, filter: Option<usize>) -> &EvalResult {
        let s = snapshot(r, n);
        match filter {
            Some(k) => &s.filtered[k],
            None => &s.eval,
        }
    }
    let band = |n: u64, value: &dyn Fn(&JobResult) -> f64| {
        let v: Vec<f64> = runs.iter().map(|r| value(r)).collect();
        stratified_bootstrap(std::slice::from_ref(&v), &iqm, 1000, n)
    };
    EvalCurve {
        task: task.to_string(),
        label,
        seeds: runs.iter().map(|r| r.job.seed).collect(),
        episode_return: steps
            .iter()
            .map(|&n| band(n, &|r| pick(r, n, filter).mean_return))
            .collect(),
        episode_cost: steps
            .iter()
            .map(|&n| band(n, &|r| pick(r, n, filter).mean_cost))
            .collect(),
        max_episode_cost: steps
            .iter()
            .map(|&n| {
                runs.iter()
                    .flat_map(|r| pick(r, n, filter).costs.iter().copied())
                    .fold(f64::NEG_INFINITY, f64::max)
            })
            .collect(),
        env_steps: steps.to_vec(),
    }
}

/// `r`'s snapshot of `n` env steps (one every run of the curve has).
fn snapshot(r: &JobResult, n: u64) -> &super::execute::SnapshotEval {
    r.snapshot_evals
        .iter()
        .find(|s| s.env_steps == n)
        .expect("the curve keeps the snapshots every run has")
}

/// One SVG per task with evaluation curves: the return and the cost of the evaluated policy at
/// each snapshot, IQM over seeds with its band, and the costliest episode, with the cost limit
/// drawn on both cost panels.
pub fn write_eval_curves(
    curves: &[EvalCurve],
    dir: &Path,
    cost_limit: f64,
) -> Result<Vec<PathBuf>> {
    use crate::viz::plot::{Band, BandPanel, write_band_chart};
    let limit = format!("cost limit {cost_limit}");
    let mut by_task: BTreeMap<&str, Vec<&EvalCurve>> = BTreeMap::new();
    for c in curves {
        by_task.entry(&c.task).or_default().push(c);
    }
    let mut files = Vec::new();
    for (task, curves) in by_task {
        let band = |c: &EvalCurve, v: &[Interval]| Band {
            label: format!("{}, {} seeds", c.label, c.seeds.len()),
            x: c.env_steps.iter().map(|&n| n as f64).collect(),
            mean: v.iter().map(|i| i.estimate).collect(),
            low: v.iter().map(|i| i.low).collect(),
            high: v.iter().map(|i| i.high).collect(),
        };
        let returns: Vec<Band> = curves.iter().map(|c| band(c, &c.episode_return)).collect();
        let costs: Vec<Band> = curves.iter().map(|c| band(c, &c.episode_cost)).collect();
        let worst: Vec<Band> = curves
            .iter()
            .map(|c| Band {
                label: format!("{}, {} seeds", c.label, c.seeds.len()),
                x: c.env_steps.iter().map(|&n| n as f64).collect(),
                mean: c.max_episode_cost.clone(),
                low: c.max_episode_cost.clone(),
                high: c.max_episode_cost.clone(),
            })
            .collect();
        let path = dir.join(format!("eval_curves_{task}.svg"));
        write_band_chart(
            &path,
            &format!(
                "{task}: the deterministic policy at each snapshot (IQM over seeds, 95 % bootstrap band)"
            ),
            "env steps",
            &[
                BandPanel::new("evaluation return", &returns),
                BandPanel::new("evaluation cost", &costs).with_limit(&limit, cost_limit),
                BandPanel::new("costliest episode", &worst).with_limit(&limit, cost_limit),
            ],
        )?;
        files.push(path);
    }
    Ok(files)
}
