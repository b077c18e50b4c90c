//! `report`: statistics over seeds of finished jobs, per task and method — mean, median and IQM
//! of the evaluation return and cost with stratified-bootstrap 95 % intervals, the probability
//! of improvement between methods, learning curves with interval bands, as markdown, JSON and
//! SVG.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::execute::{JobResult, RESULT_FILE};
use crate::error::{Error, Result};
use crate::stats::{
    Interval, iqm, mean, median, probability_of_improvement_interval, stratified_bootstrap,
};

/// Bootstrap resamples per interval.
pub const BOOTSTRAP_REPS: usize = 2000;

/// Mean, median and IQM of one metric over seeds.
#[derive(Debug, Clone, Serialize)]
pub struct MetricStats {
    /// Mean over seeds, with its bootstrap interval.
    pub mean: Interval,
    /// Median over seeds, with its bootstrap interval.
    pub median: Interval,
    /// Interquartile mean over seeds, with its bootstrap interval.
    pub iqm: Interval,
}

/// One row: a task, a method (training method + evaluation mode), its seeds' figures.
#[derive(Debug, Clone, Serialize)]
pub struct GroupStats {
    /// Task CLI name.
    pub task: String,
    /// e.g. `mappo`, `mappo-lag25`, `mappo + filter-h10`.
    pub method: String,
    /// Physics engine (`rapier`, `rapier-rigid`, `mujoco`).
    pub backend: String,
    /// Env-step budget of the training runs.
    pub steps: u64,
    /// The grid's `MappoConfig` overrides (`{}`: the defaults); runs with different overrides
    /// are different rows.
    pub config: String,
    /// The seeds in the row, in the order the results were read.
    pub seeds: Vec<u64>,
    /// Per seed, the mean return of its evaluation episodes; statistics over seeds.
    pub episode_return: MetricStats,
    /// Per seed, the mean cost of its evaluation episodes; statistics over seeds.
    pub episode_cost: MetricStats,
    /// Per seed, the mean cost of the training episodes over the whole run (what training
    /// itself paid; per iteration, the episodes that finished in it).
    pub training_cost: MetricStats,
    /// Per seed (as `seeds`), the mean evaluation return.
    pub returns: Vec<f64>,
    /// Per seed (as `seeds`), the mean evaluation cost.
    pub costs: Vec<f64>,
    /// Per seed (as `seeds`), the mean training-episode cost (NaN when no episode finished).
    pub training_costs: Vec<f64>,
    /// Evaluation episodes over all the row's seeds.
    pub episodes: usize,
    /// Of those, the episodes whose cost is above the report's cost limit: the constraint is
    /// per episode, and a mean under the limit can hide them.
    pub episodes_over_limit: usize,
    /// The costliest evaluation episode of any seed (`None` for a row without episodes).
    pub max_episode_cost: Option<f64>,
}

/// P(method a beats method b) on one task: higher return, and lower cost.
#[derive(Debug, Clone, Serialize)]
pub struct Improvement {
    /// Task CLI name.
    pub task: String,
    /// The first row: its `method`, followed by its config in backticks where it has one.
    pub a: String,
    /// The second method.
    pub b: String,
    /// P(a's return > b's), with its bootstrap interval.
    pub higher_return: Interval,
    /// P(a's cost < b's), with its bootstrap interval.
    pub lower_cost: Interval,
}

/// The whole report: rows and pairwise comparisons (written as `report.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Job results read.
    pub runs: usize,
    /// The per-episode cost limit the rows' episodes are counted against and the figures draw.
    pub cost_limit: f64,
    /// One row per (task, method, backend, budget, config, evaluation).
    pub groups: Vec<GroupStats>,
    /// Every pair of rows that share task, backend and budget (rows of different configs too:
    /// their labels carry the config).
    pub improvements: Vec<Improvement>,
    /// The evaluated policy at each training snapshot, per training method (where the jobs
    /// evaluated their snapshots).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub eval_curves: Vec<super::eval_curves::EvalCurve>,
    /// The training episodes' cost summed over each training's run, per task and method.
    pub cost_curves: Vec<super::cost_curves::CostCurve>,
}

/// The per-episode cost limit of the Safety-Gymnasium velocity tasks, which reports count
/// evaluation episodes against unless told otherwise.
pub const DEFAULT_COST_LIMIT: f64 = 25.0;

/// Every `result.json` under the given folders: a job folder, a sweep output (`jobs/*`), or any
/// folder above them.
pub fn find_results(dirs: &[PathBuf]) -> Result<Vec<JobResult>> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>, depth: usize) {
        if dir.join(RESULT_FILE).is_file() {
            out.push(dir.join(RESULT_FILE));
            return;
        }
        if depth == 0 {
            return;
        }
        if let Ok(entries) = std::fs::read_dir(dir) {
            let mut subs: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_dir())
                .collect();
            subs.sort();
            for s in subs {
                walk(&s, out, depth - 1);
            }
        }
    }
    let mut files = Vec::new();
    for d in dirs {
        walk(d, &mut files, 3);
    }
    files.sort();
    files.dedup();
    files
        .iter()
        .map(|p| {
            let text = std::fs::read_to_string(p).map_err(|source| Error::Io {
                path: p.clone(),
                source,
            })?;
            serde_json::from_str(&text).map_err(|e| Error::Checkpoint {
                path: p.clone(),
                message: format!("not a sweep job result: {e}"),
            })
        })
        .collect()
}

fn fnv(text: &str) -> u64 {
    super::fnv1a(text.bytes())
}

fn metric(values: &[f64], seed: u64) -> MetricStats {
    let strata = [values.to_vec()];
    MetricStats {
        mean: stratified_bootstrap(&strata, &mean, BOOTSTRAP_REPS, seed),
        median: stratified_bootstrap(&strata, &median, BOOTSTRAP_REPS, seed + 1),
        iqm: stratified_bootstrap(&strata, &iqm, BOOTSTRAP_REPS, seed + 2),
    }
}

/// The row name of a job's `i`-th evaluation: the method, and the MPC mode, horizon and
/// settings overrides when there is one.
fn row_method(r: &JobResult, i: usize) -> String {
    match r.job.evals.get(i) {
        Some(mode) if mode.mpc != super::spec::EvalKind::Off => {
            format!("{} + {}", r.job.method.label(), mode.label())
        }
        _ => r.job.method.label(),
    }
}

/// What else must agree for two evaluations to share a row: the evaluation episodes and, for
/// MPC rows, the predictor's data loop.
fn eval_key(r: &JobResult, i: usize) -> String {
    let mpc = r
        .job
        .evals
        .get(i)
        .is_some_and(|m| m.mpc != super::spec::EvalKind::Off);
    let predictor = if mpc {
        serde_json::to_string(&r.job.predictor).expect("serialises")
    } else {
        String::new()
    };
    format!("{}|{}|{predictor}", r.job.eval_episodes, r.job.eval_seed)
}

/// The mean training-episode cost over a run's iterations (NaN when no episode finished).
fn training_cost(r: &JobResult) -> f64 {
    let c: Vec<f64> = r.curve.iter().filter_map(|p| p.2).collect();
    if c.is_empty() {
        return f64::NAN;
    }
    c.iter().sum::<f64>() / c.len() as f64
}

/// Per seed of a row: its seeds, mean returns, mean costs, training costs, and every
/// evaluation episode's cost.
#[derive(Default)]
struct Seeds {
    seeds: Vec<u64>,
    returns: Vec<f64>,
    costs: Vec<f64>,
    training_costs: Vec<f64>,
    episode_costs: Vec<f64>,
}

/// Groups results by (task, method, backend, budget) and computes the statistics; evaluation
/// episodes are counted against `cost_limit`.
pub fn build_report(results: &[JobResult], cost_limit: f64) -> Report {
    type Key = (String, String, String, u64, String, String);
    let mut groups: BTreeMap<Key, Seeds> = BTreeMap::new();
    for r in results {
        let config = serde_json::to_string(&r.job.config).expect("serialises");
        for (i, e) in r.evals.iter().enumerate() {
            let key = (
                r.job.task.clone(),
                row_method(r, i),
                r.job.backend.name().to_string(),
                r.job.steps,
                config.clone(),
                eval_key(r, i),
            );
            let g = groups.entry(key).or_default();
            // The same training (config is in the key) evaluated the same way by two jobs
            // that differ elsewhere (say, another MPC horizon) is one seed, counted once.
            if g.seeds.contains(&r.job.seed) {
                continue;
            }
            g.seeds.push(r.job.seed);
            g.returns.push(e.mean_return);
            g.costs.push(e.mean_cost);
            g.training_costs.push(training_cost(r));
            g.episode_costs.extend(&e.costs);
        }
    }
    let stats: Vec<GroupStats> = groups
        .into_iter()
        .map(
            |(
                (task, method, backend, steps, config, evaluation),
                Seeds {
                    seeds,
                    returns,
                    costs,
                    training_costs,
                    episode_costs,
                },
            )| {
                // Resampling seeded by the row itself: adding rows to a report leaves the
                // others' intervals unchanged.
                let seed = fnv(&format!(
                    "{task}|{method}|{backend}|{steps}|{config}|{evaluation}"
                ));
                GroupStats {
                    episode_return: metric(&returns, seed),
                    episode_cost: metric(&costs, seed ^ 0x5555),
                    training_cost: metric(&training_costs, seed ^ 0xaaaa),
                    training_costs,
                    episodes: episode_costs.len(),
                    episodes_over_limit: episode_costs.iter().filter(|&&c| c > cost_limit).count(),
                    max_episode_cost: episode_costs.iter().copied().reduce(f64::max),
                    task,
                    method,
                    backend,
                    steps,
                    config,
                    seeds,
                    returns,
                    costs,
                }
            },
        )
        .collect();
    let mut improvements = Vec::new();
    // A row's name in a comparison: its method, and its config where it has one (a sweep that
    // varies a `MappoConfig` field compares the variants of one method).
    let label = |g: &GroupStats| match g.config.as_str() {
        "{}" => g.method.clone(),
        config => format!("{} `{config}`", g.method),
    };
    for (i, a) in stats.iter().enumerate() {
        for b in stats.iter().skip(i + 1) {
            if (&a.task, &a.backend, a.steps) != (&b.task, &b.backend, b.steps) {
                continue;
            }
            let neg = |v: &[f64]| v.iter().map(|x| -x).collect::<Vec<_>>();
            let (la, lb) = (label(a), label(b));
            improvements.push(Improvement {
                task: a.task.clone(),
                higher_return: probability_of_improvement_interval(
                    std::slice::from_ref(&a.returns),
                    std::slice::from_ref(&b.returns),
                    BOOTSTRAP_REPS,
                    fnv(&format!("{}|{la}|{lb}|return", a.task)),
                ),
                lower_cost: probability_of_improvement_interval(
                    &[neg(&a.costs)],
                    &[neg(&b.costs)],
                    BOOTSTRAP_REPS,
                    fnv(&format!("{}|{la}|{lb}|cost", a.task)),
                ),
                a: la,
                b: lb,
            });
        }
    }
    Report {
        runs: results.len(),
        cost_limit,
        groups: stats,
        improvements,
        eval_curves: super::eval_curves::eval_curves(results),
        cost_curves: super::cost_curves::cost_curves(results),
    }
}

fn fmt(i: &Interval) -> String {
    format!("{:.1} [{:.1}, {:.1}]", i.estimate, i.low, i.high)
}

/// The report as a markdown document.
pub fn markdown(r: &Report) -> String {
    let mut s = format!(
        "# Sweep report\n\n{} runs. Per task and method: evaluation return and cost over seeds (the mean of each run's deterministic evaluation episodes), as estimate [95 % stratified-bootstrap interval, {BOOTSTRAP_REPS} resamples]; the evaluation episodes over the cost limit ({}) of all the row's episodes, and the costliest of them.\n\n",
        r.runs, r.cost_limit
    );
    s += "| task | method | backend | steps | config | seeds | return: mean | median | IQM | cost: mean | median | IQM | episodes over the limit | costliest episode | training cost (run mean) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for g in &r.groups {
        s += &format!(
            "| {} | {} | {} | {:.0e} | `{}` | {} | {} | {} | {} | {} | {} | {} | {} of {} | {} | {} |\n",
            g.task,
            g.method,
            g.backend,
            g.steps as f64,
            g.config,
            g.seeds.len(),
            fmt(&g.episode_return.mean),
            fmt(&g.episode_return.median),
            fmt(&g.episode_return.iqm),
            fmt(&g.episode_cost.mean),
            fmt(&g.episode_cost.median),
            fmt(&g.episode_cost.iqm),
            g.episodes_over_limit,
            g.episodes,
            g.max_episode_cost
                .map_or_else(|| "–".to_string(), |c| format!("{c:.1}")),
            fmt(&g.training_cost.mean),
        );
    }
    if !r.improvements.is_empty() {
        s += "\nProbability of improvement P(A > B) over seeds (Mann–Whitney, with its bootstrap interval): a higher return, and a lower cost.\n\n| task | A | B | P(return A > B) | P(cost A < B) |\n|---|---|---|---|---|\n";
        for p in &r.improvements {
            let f = |i: &Interval| format!("{:.2} [{:.2}, {:.2}]", i.estimate, i.low, i.high);
            s += &format!(
                "| {} | {} | {} | {} | {} |\n",
                p.task,
                p.a,
                p.b,
                f(&p.higher_return),
                f(&p.lower_cost)
            );
        }
    }
    s
}

/// Learning curves per task: each training method's mean episode return and cost per
/// iteration over seeds, with a 95 % bootstrap band (one SVG per task).
pub fn write_curves(results: &[JobResult], dir: &Path, cost_limit: f64) -> Result<Vec<PathBuf>> {
    use crate::viz::plot::{Band, BandPanel, write_band_chart};
    let limit = format!("cost limit {cost_limit}");
    let by_task = super::eval_curves::trainings(results);
    let mut files = Vec::new();
    for (task, methods) in by_task {
        let mut bands: [Vec<Band>; 2] = [Vec::new(), Vec::new()];
        for (label, runs) in &methods {
            let len = runs.iter().map(|r| r.curve.len()).min().unwrap_or(0);
            for (k, band) in bands.iter_mut().enumerate() {
                let (mut x, mut m, mut lo, mut hi) =
                    (Vec::new(), Vec::new(), Vec::new(), Vec::new());
                for i in 0..len {
                    let v: Vec<f64> = runs
                        .iter()
                        .filter_map(|r| if k == 0 { r.curve[i].1 } else { r.curve[i].2 })
                        .collect();
                    let ci = stratified_bootstrap(std::slice::from_ref(&v), &mean, 500, i as u64);
                    x.push(runs[0].curve[i].0 as f64);
                    m.push(if v.is_empty() { f64::NAN } else { ci.estimate });
                    lo.push(ci.low);
                    hi.push(ci.high);
                }
                band.push(Band {
                    label: format!("{label}, {} seeds", runs.len()),
                    x,
                    mean: m,
                    low: lo,
                    high: hi,
                });
            }
        }
        let path = dir.join(format!("curves_{task}.svg"));
        write_band_chart(
            &path,
            &format!(
                "{task}: training episode return and cost (mean over seeds, 95 % bootstrap band)"
            ),
            "env steps",
            &[
                BandPanel::new("episode return", &bands[0]),
                BandPanel::new("episode cost", &bands[1]).with_limit(&limit, cost_limit),
            ],
        )?;
        files.push(path);
    }
    Ok(files)
}

/// Writes `report.md`, `report.json` and the curves into `dir`, counting evaluation episodes
/// against `cost_limit`; returns the markdown path.
pub fn write_report(results: &[JobResult], dir: &Path, cost_limit: f64) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).map_err(|source| Error::Io {
        path: dir.into(),
        source,
    })?;
    let report = build_report(results, cost_limit);
    let mut curves = write_curves(results, dir, cost_limit)?;
    curves.extend(super::eval_curves::write_eval_curves(
        &report.eval_curves,
        dir,
        cost_limit,
    )?);
    curves.extend(super::cost_curves::write_cost_curves(
        &report.cost_curves,
        dir,
        cost_limit,
    )?);
    let mut md = markdown(&report);
    for c in &curves {
        if let Some(name) = c.file_name() {
            md += &format!("\n![{0}]({0})\n", name.to_string_lossy());
        }
    }
    let json = dir.join("report.json");
    std::fs::write(
        &json,
        serde_json::to_string_pretty(&report).expect("serialises"),
    )
    .map_err(|source| Error::Io {
        path: json.clone(),
        source,
    })?;
    let path = dir.join("report.md");
    std::fs::write(&path, md).map_err(|source| Error::Io {
        path: path.clone(),
        source,
    })?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::execute::EvalResult;
    use crate::sweep::spec::{EvalMode, Method, PredictorPlan};

    fn result(method: Method, seed: u64, ret: f64, cost: f64) -> JobResult {
        let job = crate::sweep::Job {
            task: "swimmer-2x1".into(),
            seed,
            steps: 300,
            backend: crate::sweep::SweepBackend::Rapier,
            method,
            config: Default::default(),
            eval_episodes: 1,
            eval_seed: 0,
            evals: vec![EvalMode {
                mpc: crate::sweep::EvalKind::Off,
                horizon: 0,
                settings: Default::default(),
            }],
            predictor: PredictorPlan::default(),
            snapshot_evals: false,
        };
        JobResult {
            id: job.id(),
            curve: (1..=3)
                .map(|i| {
                    (
                        100 * i,
                        Some(ret * i as f64 / 3.0),
                        if i == 2 { None } else { Some(cost) },
                    )
                })
                .collect(),
            evals: vec![EvalResult {
                mode: crate::sweep::EvalKind::Off,
                horizon: 0,
                mean_return: ret,
                mean_cost: cost,
                mean_length: 1000.0,
                returns: vec![ret],
                costs: vec![cost],
                fallbacks: 0,
            }],
            policy_checksum: String::new(),
            snapshot_evals: Vec::new(),
            job,
        }
    }

    #[test]
    fn snapshot_evaluations_make_curves_at_the_snapshots_every_seed_has() {
        use crate::sweep::execute::SnapshotEval;
        let snap = |steps: u64, ret: f64, costs: Vec<f64>| SnapshotEval {
            filtered: Vec::new(),
            env_steps: steps,
            eval: EvalResult {
                mean_return: ret,
                mean_cost: costs.iter().sum::<f64>() / costs.len() as f64,
                costs,
                ..result(Method::Mappo, 0, 0.0, 0.0).evals[0].clone()
            },
        };
        let mut a = result(Method::Mappo, 0, 10.0, 1.0);
        a.snapshot_evals = vec![
            snap(100, 1.0, vec![0.0, 2.0]),
            snap(200, 3.0, vec![30.0, 0.0]),
        ];
        let mut b = result(Method::Mappo, 1, 10.0, 1.0);
        // Seed 1 has only the first snapshot, so the curve keeps that one; seed 2 has none and
        // is left out of it.
        b.snapshot_evals = vec![snap(100, 3.0, vec![4.0, 0.0])];
        let c = result(Method::Mappo, 2, 10.0, 1.0);
        let dir = std::env::temp_dir().join(format!("dsm-eval-curves-{}", std::process::id()));
        let r = build_report(&[a, b, c.clone()], DEFAULT_COST_LIMIT);
        assert_eq!(r.eval_curves.len(), 1);
        let curve = &r.eval_curves[0];
        assert_eq!(
            (curve.seeds.clone(), curve.env_steps.clone()),
            (vec![0, 1], vec![100])
        );
        assert_eq!(curve.episode_return[0].estimate, 2.0);
        assert_eq!(curve.episode_cost[0].estimate, 1.5);
        assert_eq!(curve.max_episode_cost, vec![4.0]);
        write_report(&[c], &dir, DEFAULT_COST_LIMIT).unwrap();
        assert!(
            !dir.join("eval_curves_swimmer-2x1.svg").exists(),
            "no snapshots, no evaluation curves"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn variants_of_one_method_are_compared_under_their_configs() {
        let with = |config: &str, seed: u64, ret: f64| {
            let mut r = result(Method::Mappo, seed, ret, 1.0);
            r.job.config = serde_json::from_str(config).unwrap();
            r
        };
        let results: Vec<JobResult> = (0..3)
            .map(|s| with("{}", s, 10.0 + s as f64))
            .chain((0..3).map(|s| with(r#"{"gamma": 0.9}"#, s, 20.0 + s as f64)))
            .collect();
        let r = build_report(&results, DEFAULT_COST_LIMIT);
        assert_eq!(r.groups.len(), 2);
        assert_eq!(r.improvements.len(), 1, "{:?}", r.improvements);
        let p = &r.improvements[0];
        let labels = [p.a.as_str(), p.b.as_str()];
        assert!(labels.contains(&"mappo"), "{labels:?}");
        assert!(labels.contains(&r#"mappo `{"gamma":0.9}`"#), "{labels:?}");
        let variant_first = p.a != "mappo";
        let expected = if variant_first { 1.0 } else { 0.0 };
        assert_eq!(p.higher_return.estimate, expected);
    }

    #[test]
    fn groups_seeds_compares_methods_and_draws_bands() {
        let lag = Method::MappoLagrangian {
            cost_limit: 25.0,
            pid: false,
        };
        let results: Vec<JobResult> = (0..4)
            .map(|s| result(Method::Mappo, s, 10.0 + s as f64, 50.0))
            .chain((0..4).map(|s| result(lag.clone(), s, 5.0 + s as f64, 10.0)))
            .collect();
        let mut twice = results.clone();
        twice.push(results[0].clone());
        let r = build_report(&twice, DEFAULT_COST_LIMIT);
        assert_eq!(r.groups.len(), 2);
        let mappo = r.groups.iter().find(|g| g.method == "mappo").unwrap();
        assert_eq!(
            mappo.seeds,
            vec![0, 1, 2, 3],
            "a seed evaluated twice counts once"
        );
        assert_eq!(mappo.episode_return.mean.estimate, 11.5);
        assert_eq!(mappo.episode_return.iqm.estimate, 11.5);
        // One episode per seed at cost 50 (MAPPO) and 10 (the Lagrangian), limit 25.
        assert_eq!((mappo.episodes, mappo.episodes_over_limit), (4, 4));
        assert_eq!(mappo.max_episode_cost, Some(50.0));
        let lag_row = r.groups.iter().find(|g| g.method == "mappo-lag25").unwrap();
        assert_eq!(
            (lag_row.episodes_over_limit, lag_row.max_episode_cost),
            (0, Some(10.0))
        );
        // The training cost summed: 100 steps at 50 per 1000-step episode, then an iteration
        // with no finished episode, then 200 more steps' worth: 5 + 10.
        let paid = r
            .cost_curves
            .iter()
            .find(|c| c.label.starts_with("mappo (") && c.task == "swimmer-2x1")
            .unwrap();
        assert_eq!((paid.horizon, paid.seeds.len()), (1000, 4));
        assert_eq!(paid.env_steps, vec![100, 200, 300]);
        assert_eq!(paid.total.estimate, 15.0);
        assert_eq!(paid.cumulative_cost[1].estimate, 5.0);
        let i = &mappo.episode_return.mean;
        assert!(i.low >= 10.0 && i.high <= 13.0 && i.low < i.high, "{i:?}");
        // MAPPO always has the higher return, the Lagrangian always the lower cost.
        let p = &r.improvements[0];
        let mappo_first = p.a == "mappo";
        assert_eq!(
            p.higher_return.estimate,
            if mappo_first { 1.0 } else { 0.0 }
        );
        assert_eq!(p.lower_cost.estimate, if mappo_first { 0.0 } else { 1.0 });
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().to_path_buf();
        let md = std::fs::read_to_string(write_report(&results, &dir, DEFAULT_COST_LIMIT).unwrap())
            .unwrap();
        assert!(
            md.contains("| swimmer-2x1 | mappo | rapier | 3e2 | `{}` | 4 | 11.5 ["),
            "{md}"
        );
        assert!(md.contains("| 4 of 4 | 50.0 |"), "{md}");
        assert!(md.contains("training_cost_swimmer-2x1.svg"), "{md}");
        let paid_svg = std::fs::read_to_string(dir.join("training_cost_swimmer-2x1.svg")).unwrap();
        assert!(paid_svg.contains("25 in every episode"), "{paid_svg}");
        let svg = std::fs::read_to_string(dir.join("curves_swimmer-2x1.svg")).unwrap();
        // Two methods × (return band + mean line) and the cost curve split by its gap.
        assert_eq!(svg.matches("<polygon").count(), 2 + 2 * 2, "{svg}");
        // Mean lines are the coloured polylines inside the plotting area (axes and ticks are
        // black; the legend's samples sit right of x = 710).
        let data_lines = svg
            .split("<polyline")
            .skip(1)
            .filter(|p| !p.contains("stroke=\"#000000\""))
            .filter(|p| {
                let pts = p.split("points=\"").nth(1).unwrap_or("");
                let x: f64 = pts
                    .split(',')
                    .next()
                    .unwrap_or("1e9")
                    .parse()
                    .unwrap_or(1e9);
                x < 710.0
            })
            .count();
        assert_eq!(data_lines, 2, "{svg}");
        assert_eq!(svg.matches("<circle").count(), 2 * 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
