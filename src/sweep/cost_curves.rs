//! What training itself paid: per task and training method, the cost of the training episodes
//! summed over the run against env steps (IQM over seeds with a 95 % band), the figure the
//! field's benchmarks draw beside the return. A method that is safe once trained can still have
//! paid for it while it learned; this is where that shows.
//!
//! A job's result keeps, per training iteration, the mean cost of the episodes that finished in
//! it, not their number. The sum counts those episodes as the env steps since the last
//! iteration with a finished episode, divided by the episode horizon. That is exact where every
//! episode runs the full horizon and an iteration's rollout per env is a multiple of it
//! (HalfCheetah and the Swimmer never terminate early, and the default rollout of 1000 steps
//! per env is their horizon: each iteration finishes `n_envs` episodes); it undercounts where
//! episodes end early (a falling Ant's), which pay less than a full episode would.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::execute::{JobResult, env_config};
use crate::error::Result;
use crate::stats::{Interval, iqm, stratified_bootstrap};

/// Resamples per point of the band.
const BAND_RESAMPLES: usize = 500;
/// At most this many points of each curve go into `report.json` (the figure draws them all).
pub const JSON_POINTS: usize = 100;

/// One training method's cumulative training cost on one task.
#[derive(Debug, Clone, Serialize)]
pub struct CostCurve {
    /// Task CLI name.
    pub task: String,
    /// The training method with its backend, budget and config (as the other curves' legends).
    pub label: String,
    /// The seeds summed.
    pub seeds: Vec<u64>,
    /// The episode horizon the sum counts episodes in (see the module's notes).
    pub horizon: usize,
    /// Env steps of the points kept (every iteration's up to [`JSON_POINTS`], then evenly
    /// spaced, the last iteration always).
    pub env_steps: Vec<u64>,
    /// At those points: the IQM over seeds of each seed's summed training cost, with its 95 %
    /// stratified-bootstrap interval.
    pub cumulative_cost: Vec<Interval>,
    /// The same at the end of the runs (the iterations every seed has).
    pub total: Interval,
    /// Every iteration's env steps and band, for the figure (the JSON keeps `env_steps`).
    #[serde(skip)]
    every_point: Vec<(u64, Interval)>,
}

/// A run's training cost summed after each iteration: each iteration with finished episodes
/// adds their mean cost × (env steps since the last such iteration) / `horizon`.
pub fn cumulative_cost(curve: &[(u64, Option<f64>, Option<f64>)], horizon: usize) -> Vec<f64> {
    let (mut total, mut since, mut previous) = (0.0, 0u64, 0u64);
    curve
        .iter()
        .map(|&(steps, _, cost)| {
            since += steps.saturating_sub(previous);
            previous = steps;
            if let Some(c) = cost {
                total += c * since as f64 / horizon.max(1) as f64;
                since = 0;
            }
            total
        })
        .collect()
}

/// The cumulative training cost of every training per task, over the iterations all its seeds
/// have (runs whose task is unknown to this build are left out).
pub fn cost_curves(results: &[JobResult]) -> Vec<CostCurve> {
    let mut curves = Vec::new();
    for (task, methods) in super::eval_curves::trainings(results) {
        for (label, runs) in methods {
            let Some(horizon) = runs.first().and_then(|r| horizon(r)) else {
                continue;
            };
            let sums: Vec<Vec<f64>> = runs
                .iter()
                .map(|r| cumulative_cost(&r.curve, horizon))
                .collect();
            let len = sums.iter().map(Vec::len).min().unwrap_or(0);
            if len == 0 {
                continue;
            }
            let every_point: Vec<(u64, Interval)> = (0..len)
                .map(|i| {
                    let v: Vec<f64> = sums.iter().map(|s| s[i]).collect();
                    let band = std::slice::from_ref(&v);
                    let ci = stratified_bootstrap(band, &iqm, BAND_RESAMPLES, i as u64);
                    (runs[0].curve[i].0, ci)
                })
                .collect();
            let kept = kept_points(len);
            curves.push(CostCurve {
                task: task.clone(),
                seeds: runs.iter().map(|r| r.job.seed).collect(),
                horizon,
                env_steps: kept.iter().map(|&i| every_point[i].0).collect(),
                cumulative_cost: kept.iter().map(|&i| every_point[i].1).collect(),
                total: every_point[len - 1].1,
                label,
                every_point,
            });
        }
    }
    curves
}

/// The episode horizon of a run's task (`None` for a task this build does not know).
fn horizon(r: &JobResult) -> Option<usize> {
    let env = env_config(&r.job).ok()?;
    Some(
        env.max_episode_steps
            .unwrap_or(env.task.spec().max_episode_steps),
    )
}

/// Indices of the points a curve keeps in the JSON: all of them up to [`JSON_POINTS`], else
/// evenly spaced ones ending on the last.
fn kept_points(len: usize) -> Vec<usize> {
    if len <= JSON_POINTS {
        return (0..len).collect();
    }
    let mut v: Vec<usize> = (1..=JSON_POINTS)
        .map(|k| (k * len).div_ceil(JSON_POINTS) - 1)
        .collect();
    v.dedup();
    v
}

/// One SVG per task: each training's summed training cost against env steps, IQM over seeds
/// with its band, on a log axis (an unconstrained run pays orders of magnitude more than a
/// safe one), beside what a run paying the limit in every episode pays.
pub fn write_cost_curves(
    curves: &[CostCurve],
    dir: &Path,
    cost_limit: f64,
) -> Result<Vec<PathBuf>> {
    use crate::viz::plot::{Band, BandPanel, write_band_chart};
    let mut by_task: BTreeMap<&str, Vec<Band>> = BTreeMap::new();
    for c in curves {
        let points = &c.every_point;
        by_task.entry(&c.task).or_default().push(Band {
            label: format!("{}, {} seeds", c.label, c.seeds.len()),
            x: points.iter().map(|p| p.0 as f64).collect(),
            mean: points.iter().map(|p| p.1.estimate).collect(),
            low: points.iter().map(|p| p.1.low).collect(),
            high: points.iter().map(|p| p.1.high).collect(),
        });
    }
    let mut files = Vec::new();
    for (task, mut bands) in by_task {
        let horizon = curves
            .iter()
            .find(|c| c.task == task)
            .map_or(1, |c| c.horizon);
        if let Some(longest) = bands.iter().max_by_key(|b| b.x.len()) {
            bands.push(paying_the_limit(&longest.x, cost_limit, horizon));
        }
        let path = dir.join(format!("training_cost_{task}.svg"));
        write_band_chart(
            &path,
            &format!(
                "{task}: the training episodes' cost summed over the run (IQM over seeds, 95 % bootstrap band)"
            ),
            "env steps",
            &[BandPanel::new("training cost paid so far (log scale)", &bands).log_y()],
        )?;
        files.push(path);
    }
    Ok(files)
}

/// The reference line: what a run that pays exactly `cost_limit` in every episode has paid
/// after each of `x` env steps.
fn paying_the_limit(x: &[f64], cost_limit: f64, horizon: usize) -> crate::viz::plot::Band {
    let paid: Vec<f64> = x
        .iter()
        .map(|&n| cost_limit * n / horizon.max(1) as f64)
        .collect();
    crate::viz::plot::Band {
        label: format!("{cost_limit} in every episode (the limit)"),
        x: x.to_vec(),
        mean: paid.clone(),
        low: paid.clone(),
        high: paid,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sum_counts_episodes_by_the_steps_they_took() {
        // Iterations of 2000 steps, horizon 1000: two episodes finish each time.
        let curve = [
            (2000, Some(0.0), Some(3.0)),
            (4000, Some(0.0), Some(5.0)),
            // No episode finished in this iteration: its steps count with the next finish.
            (5000, Some(0.0), None),
            (6000, Some(0.0), Some(1.0)),
        ];
        assert_eq!(cumulative_cost(&curve, 1000), vec![6.0, 16.0, 16.0, 18.0]);
        assert!(cumulative_cost(&[], 1000).is_empty());
    }

    #[test]
    fn a_long_curve_keeps_evenly_spaced_points_ending_on_the_last() {
        assert_eq!(kept_points(3), vec![0, 1, 2]);
        let k = kept_points(1000);
        assert_eq!(k.len(), JSON_POINTS);
        assert_eq!((k[0], k[JSON_POINTS - 1]), (9, 999));
        assert!(k.windows(2).all(|w| w[1] - w[0] == 10));
    }
}
