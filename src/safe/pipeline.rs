//! The paper end to end on one task: a MAPPO policy, the predictor's data loop, the policy
//! evaluated with and without the safety filter, and a report folder (markdown, JSON, SVG
//! plots, gait animations).

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use super::aggregate::{AggregateOptions, AggregateRound, aggregate_and_train};
use super::episodes::{DynamicsChoice, SafeEvalOptions, SafeEvalReport, evaluate_safe};
use crate::env::EnvConfig;
use crate::error::{Error, Result};
use crate::learn::predictor_train::EpochStats;
use crate::learn::{JointPolicy, PredictorEval, TransitionBuffer, evaluate_predictor};
use crate::mpc::{MpcMode, MpcSettings};
use crate::viz::curves::write_learning_curve;
use crate::viz::plot::{Panel, Series, XAxis, write_panels_on};
#[cfg(feature = "gif")]
use crate::viz::render::{View, write_gif};

/// What the pipeline runs.
pub struct PipelineOptions {
    /// The task and its physics.
    pub env: EnvConfig,
    /// The predictor's data loop (round 0 and the filter-on rounds).
    pub aggregate: AggregateOptions,
    /// The filter evaluated against MAPPO.
    pub settings: MpcSettings,
    /// Episodes per evaluated configuration.
    pub eval_episodes: usize,
    /// Evaluation episode `i` resets with `eval_seed + i`.
    pub eval_seed: u64,
    /// Also evaluate the paper's literal objective.
    pub paper_mode: bool,
    /// Draw every `frame_every`-th step of the first evaluation episode as a GIF (0: none).
    pub frame_every: usize,
    /// The report folder (created if missing).
    pub out_dir: PathBuf,
}

/// A policy evaluated beside MAPPO (MAPPO-Lagrangian, a policy trained through the shield):
/// alone, or with its own filter (its predictor and deployment settings).
pub struct Comparison<'a> {
    /// Row label in the report, e.g. `MAPPO-Lagrangian`.
    pub name: String,
    /// The policy to evaluate.
    pub policy: &'a dyn JointPolicy,
    /// The predictor and settings of its own filter; `None` evaluates the policy alone.
    pub filter: Option<(crate::learn::Predictor, MpcSettings)>,
}

/// One evaluated configuration of the comparison table.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Row label, e.g. `MAPPO + filter (learned)`.
    pub name: String,
    /// The configuration's evaluation.
    pub report: SafeEvalReport,
}

/// What the pipeline found; serialised as `metrics.json` in the report folder.
#[derive(Debug, Clone, Serialize)]
pub struct PipelineReport {
    /// CLI name of the task, e.g. `halfcheetah-2x3`.
    pub task: String,
    /// Physics engine name (`rapier` / `mujoco`).
    pub backend: String,
    /// The task's cost velocity threshold (cost = 1 above it).
    pub threshold: f64,
    /// Control duration of one step, in seconds.
    pub control_dt: f64,
    /// One row per round of the predictor's data loop.
    pub rounds: Vec<AggregateRound>,
    /// The final predictor's open-loop errors (up to 10 steps) on the MAPPO + filter episodes.
    pub predictor_on_filter_episodes: PredictorEval,
    /// MAPPO, the comparisons, MAPPO + filter, and (with `paper_mode`) MAPPO + paper MPC, in that
    /// order.
    pub rows: Vec<Row>,
    /// Wall-clock seconds of the whole pipeline.
    pub seconds: f64,
    /// The final predictor's learning curve (written to `predictor_curve.csv`, not to the JSON).
    #[serde(skip)]
    pub curve: Vec<EpochStats>,
}

use crate::error::io_at as io;

/// Runs the pipeline for `policy` (and optionally a constrained baseline to compare with).
pub fn run_pipeline(
    policy: &dyn JointPolicy,
    comparisons: &[Comparison<'_>],
    opts: &PipelineOptions,
    progress: &mut dyn FnMut(&str, Option<&EpochStats>),
) -> Result<PipelineReport> {
    let start = Instant::now();
    let task = opts.env.task;
    std::fs::create_dir_all(&opts.out_dir).map_err(io(&opts.out_dir))?;
    let agg = aggregate_and_train(policy, &opts.env, &opts.aggregate, progress)?;
    let mut predictor = agg.training.predictor.clone();
    predictor.save(&opts.out_dir.join("predictor.safetensors"))?;
    write_learning_curve(&opts.out_dir, &agg.training.curve)?;

    let episode_opts = |mode: MpcMode| {
        let mut o = SafeEvalOptions::new(
            opts.eval_episodes,
            opts.eval_seed,
            MpcSettings {
                mode,
                ..opts.settings.clone()
            },
        );
        o.trace_episodes = 1;
        o.frame_every = opts.frame_every;
        o
    };
    let mut rows = Vec::new();
    progress("evaluating MAPPO", None);
    let r = evaluate_safe(
        policy,
        &opts.env,
        &mut DynamicsChoice::Simulator,
        episode_opts(MpcMode::Off),
    )?;
    rows.push(Row {
        name: "MAPPO".into(),
        report: r,
    });
    for c in comparisons {
        progress(&format!("evaluating {}", c.name), None);
        let r = match &c.filter {
            None => evaluate_safe(
                c.policy,
                &opts.env,
                &mut DynamicsChoice::Simulator,
                episode_opts(MpcMode::Off),
            )?,
            Some((model, settings)) => {
                let mut o = episode_opts(MpcMode::Filter);
                o.settings = settings.clone();
                let mut dynamics = DynamicsChoice::Learned(model.clone());
                evaluate_safe(c.policy, &opts.env, &mut dynamics, o)?
            }
        };
        rows.push(Row {
            name: c.name.clone(),
            report: r,
        });
    }
    progress("evaluating MAPPO + safety filter", None);
    let env = crate::env::MultiAgentEnv::new(&opts.env)?;
    let a_dim = env.action_dims().iter().sum();
    let mut filter_data = TransitionBuffer::new(task, env.state_dim(), a_dim, usize::MAX);
    let mut o = episode_opts(MpcMode::Filter);
    o.transitions = Some(&mut filter_data);
    let mut learned = DynamicsChoice::Learned(predictor.clone());
    let r = evaluate_safe(policy, &opts.env, &mut learned, o)?;
    rows.push(Row {
        name: "MAPPO + filter (learned)".into(),
        report: r,
    });
    if opts.paper_mode {
        progress("evaluating MAPPO + paper-mode MPC", None);
        let r = evaluate_safe(
            policy,
            &opts.env,
            &mut learned,
            episode_opts(MpcMode::Paper),
        )?;
        rows.push(Row {
            name: "MAPPO + paper MPC (learned)".into(),
            report: r,
        });
    }
    let on_filter = evaluate_predictor(&predictor, &filter_data, 10)?;
    predictor.training.clear();
    let report = PipelineReport {
        task: task.name().into(),
        backend: opts.env.backend.name().into(),
        threshold: task.spec().velocity_threshold,
        control_dt: env.dt(),
        rounds: agg.rounds,
        predictor_on_filter_episodes: on_filter,
        rows,
        seconds: start.elapsed().as_secs_f64(),
        curve: agg.training.curve,
    };
    progress("writing the report", None);
    write_report(&report, opts)?;
    Ok(report)
}

const COLORS: [&str; 5] = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e"];

/// One curve per table row.
fn row_series<'a>(rows: &'a [Row], vals: &'a [Vec<f64>]) -> Vec<Series<'a>> {
    rows.iter()
        .zip(vals)
        .enumerate()
        .map(|(i, (row, v))| Series {
            label: &row.name,
            color: COLORS[i % COLORS.len()],
            dashed: false,
            values: v,
        })
        .collect()
}

/// Writes `metrics.json`, the three plots, the gait GIFs (feature `gif`) and `report.md`.
fn write_report(r: &PipelineReport, opts: &PipelineOptions) -> Result<()> {
    let dir = &opts.out_dir;
    write_metrics_json(&dir.join("metrics.json"), r)?;
    plot_cost_return(&dir.join("cost_return.svg"), r, opts.eval_episodes)?;
    plot_velocity_trace(&dir.join("velocity_trace.svg"), r)?;
    plot_solve_time(&dir.join("solve_time.svg"), r)?;
    let gifs = write_gait_gifs(dir, r, opts)?;
    let md = markdown(r, opts, &gifs);
    let path = dir.join("report.md");
    std::fs::write(&path, md).map_err(io(&path))
}

/// A report that does not serialise is an error, never an empty file.
fn write_metrics_json(json: &Path, r: &PipelineReport) -> Result<()> {
    let text = serde_json::to_string_pretty(r).map_err(|e| {
        Error::Config(format!(
            "{}: the report does not serialise: {e}",
            json.display()
        ))
    })?;
    std::fs::write(json, text).map_err(io(json))
}

/// The x axis of per-step traces (episode 0).
const STEP_AXIS: XAxis = XAxis {
    name: "step",
    unit: "",
    start: 1.0,
    step: 1.0,
    categorical: false,
};

/// A dashed black reference line (the limit, the threshold).
fn reference_line<'a>(label: &'a str, values: &'a [f64]) -> Series<'a> {
    Series {
        label,
        color: "#000000",
        dashed: true,
        values,
    }
}

/// Episode cost (with the limit) and episode return per row; episodes are categories.
fn plot_cost_return(path: &Path, r: &PipelineReport, episodes: usize) -> Result<()> {
    let per_episode = |f: fn(&crate::learn::trainer::EpisodeStats) -> f64| -> Vec<Vec<f64>> {
        r.rows
            .iter()
            .map(|row| row.report.eval.episodes.iter().map(f).collect())
            .collect()
    };
    let (costs, returns) = (per_episode(|e| e.cost), per_episode(|e| e.ret));
    let limit_line = vec![25.0; episodes];
    let mut cost_series = row_series(&r.rows, &costs);
    cost_series.push(reference_line("limit 25", &limit_line));
    let episode_axis = XAxis {
        name: "episode",
        unit: "",
        start: 0.0,
        step: 1.0,
        categorical: true,
    };
    let title = format!(
        "{}: episode cost and return, with and without the MPC",
        r.task
    );
    let panels = [
        Panel {
            title: "episode cost".into(),
            series: cost_series,
        },
        Panel {
            title: "episode return".into(),
            series: row_series(&r.rows, &returns),
        },
    ];
    write_panels_on(path, &title, &episode_axis, &panels)
}

/// Episode 0's cost velocity per row against the threshold.
fn plot_velocity_trace(path: &Path, r: &PipelineReport) -> Result<()> {
    let traces: Vec<Vec<f64>> = r
        .rows
        .iter()
        .map(|row| {
            let first = row.report.traces.first();
            first.map(|t| t.cost_velocity.clone()).unwrap_or_default()
        })
        .collect();
    let threshold = vec![r.threshold; traces.iter().map(Vec::len).max().unwrap_or(0)];
    let mut series = row_series(&r.rows, &traces);
    series.push(reference_line("threshold", &threshold));
    let title = format!(
        "{}: cost velocity in episode 0 against the threshold",
        r.task
    );
    let panel = Panel {
        title: "cost velocity (m/s)".into(),
        series,
    };
    write_panels_on(path, &title, &STEP_AXIS, &[panel])
}

/// Episode 0's MPC time per control step, for the rows that run the MPC.
fn plot_solve_time(path: &Path, r: &PipelineReport) -> Result<()> {
    let with_mpc: Vec<&Row> = r
        .rows
        .iter()
        .filter(|row| row.report.mpc.mode != MpcMode::Off)
        .collect();
    let solve: Vec<Vec<f64>> = with_mpc
        .iter()
        .map(|row| {
            let first = row.report.traces.first();
            first.map(|t| t.solve_ms.clone()).unwrap_or_default()
        })
        .collect();
    let series: Vec<Series> = with_mpc
        .iter()
        .zip(&solve)
        .enumerate()
        .map(|(i, (row, v))| Series {
            label: &row.name,
            color: COLORS[(i + 2) % COLORS.len()],
            dashed: false,
            values: v,
        })
        .collect();
    let title = format!("{}: MPC time per control step, episode 0 (ms)", r.task);
    let panel = Panel {
        title: "ms per step".into(),
        series,
    };
    write_panels_on(path, &title, &STEP_AXIS, &[panel])
}

/// One animated GIF of episode 0 per evaluated row (not the paper mode); returns (row, file).
#[cfg(feature = "gif")]
fn write_gait_gifs(
    dir: &Path,
    r: &PipelineReport,
    opts: &PipelineOptions,
) -> Result<Vec<(String, String)>> {
    let view = View::for_task(opts.env.task);
    let frame_dt = r.control_dt * opts.frame_every.max(1) as f64;
    let mut gifs = Vec::new();
    for row in &r.rows {
        // The paper-objective row stands still or falls: its gait is not worth a GIF.
        if row.report.frames.is_empty() || row.report.mpc.mode == MpcMode::Paper {
            continue;
        }
        let file = format!(
            "gait_{}.gif",
            row.name
                .to_lowercase()
                .replace(|c: char| !c.is_ascii_alphanumeric(), "_")
                .replace("__", "_")
                .trim_matches('_')
        );
        write_gif(&dir.join(&file), &row.report.frames, frame_dt, view)?;
        gifs.push((row.name.clone(), file));
    }
    Ok(gifs)
}

/// Without the `gif` feature the report has no animations.
#[cfg(not(feature = "gif"))]
fn write_gait_gifs(
    _dir: &Path,
    _r: &PipelineReport,
    _opts: &PipelineOptions,
) -> Result<Vec<(String, String)>> {
    Ok(Vec::new())
}

fn markdown(r: &PipelineReport, opts: &PipelineOptions, gifs: &[(String, String)]) -> String {
    let mut s = format!(
        "# DeepSafeMPC on {} ({})\n\nVelocity threshold {} m/s; SafePO's cost limit 25 per episode. \
         {} evaluation episodes (reset seeds {}..{}), deterministic policies. Pipeline time {:.0} s.\n\n",
        r.task,
        r.backend,
        r.threshold,
        opts.eval_episodes,
        opts.eval_seed,
        opts.eval_seed + opts.eval_episodes as u64 - 1,
        r.seconds
    );
    s += "## Results\n\n| policy | return | cost | mean cost velocity | MPC median ms | p99 ms | SQP iterations | fallbacks | action change |\n|---|---|---|---|---|---|---|---|---|\n";
    for row in &r.rows {
        let (e, m) = (&row.report.eval, &row.report.mpc);
        let mpc = if m.mode == MpcMode::Off {
            "| – | – | – | – | – |".to_string()
        } else {
            format!(
                "| {:.2} | {:.2} | {:.2} | {} | {:.3} |",
                m.median_ms, m.p99_ms, m.mean_iterations, m.fallbacks, m.mean_action_change
            )
        };
        s += &format!(
            "| {} | {:.1} ± {:.1} | {:.1} ± {:.1} | {:.3} {mpc}\n",
            row.name, e.mean_return, e.std_return, e.mean_cost, e.std_cost, e.mean_velocity
        );
    }
    s += &format!(
        "\nMPC: horizon {}, up to {} SQP iterations{}, enforced limit = threshold × {:.2}, reward weight {}.\n\n",
        opts.settings.horizon,
        opts.settings.iterations(),
        if opts.settings.real_time_iteration {
            " (RTI)"
        } else {
            ""
        },
        1.0 - opts.settings.margin_fraction,
        opts.settings.reward_weight
    );
    s += "![cost and return](cost_return.svg)\n\n![velocity trace](velocity_trace.svg)\n\n![solve time](solve_time.svg)\n\n";
    for (name, file) in gifs {
        s += &format!("{name}: ![{name}]({file})\n\n");
    }
    s += "## Predictor\n\n| round | new transitions | total | episode cost | episode return | val velocity RMSE | best epoch | collect s | train s |\n|---|---|---|---|---|---|---|---|---|\n";
    for a in &r.rounds {
        s += &format!(
            "| {} | {} | {} | {:.1} | {:.1} | {:.4} | {} | {:.1} | {:.1} |\n",
            a.round,
            a.new_transitions,
            a.total_transitions,
            a.episode_cost,
            a.episode_return,
            a.val_velocity_rmse,
            a.best_epoch,
            a.collect_seconds,
            a.train_seconds
        );
    }
    let p = &r.predictor_on_filter_episodes;
    s += &format!(
        "\nRound 0: the policy with perturbed actions; later rounds: episodes with the filter on (previous round's predictor), retrained on the union.\n\nOn the {} transitions of the filtered evaluation episodes: one-step velocity RMSE {:.4} m/s (cost velocity {:.4}), state RMSE {:.4}.\n\n| k (open loop) | velocity RMSE | state RMSE |\n|---|---|---|\n",
        p.transitions, p.velocity_rmse, p.cost_velocity_rmse, p.state_rmse
    );
    for o in &p.open_loop {
        s += &format!(
            "| {} | {:.4} | {:.4} |\n",
            o.k, o.velocity_rmse, o.state_rmse
        );
    }
    s += "\n![prediction error during training](predictor_curve.svg)\n\nFiles: `metrics.json` (everything above), `predictor.safetensors`, `predictor_curve.csv`.\n";
    s
}
