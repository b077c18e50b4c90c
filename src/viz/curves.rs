//! Learning curves drawn from what the learner records: a training run's `metrics.jsonl`
//! (episode return and cost, the shield's panel) and a predictor fit's epochs. The learner
//! writes numbers; this reporting layer draws them.

use std::path::{Path, PathBuf};

use super::plot::{Panel, Series, XAxis, write_panels_on};
use crate::env::TaskId;
use crate::error::{Error, Result};
use crate::learn::predictor_train::EpochStats;
use crate::learn::run::{CURVES_CSV, CURVES_FILE, io_err, read_metrics, read_run};

/// Writes `learning_curves.svg` (episode return and cost per iteration) and the same numbers as
/// `learning_curves.csv` (env_steps, episode_return, episode_cost, action_std, lagrange_multiplier)
/// from `metrics.jsonl`.
pub fn write_learning_curves(dir: &Path) -> Result<PathBuf> {
    let metrics = read_metrics(dir)?;
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x}"));
    let mut csv =
        String::from("env_steps,episode_return,episode_cost,action_std,lagrange_multiplier\n");
    for m in &metrics {
        csv.push_str(&format!(
            "{},{},{},{},{}\n",
            m.env_steps,
            opt(m.episode_return),
            opt(m.episode_cost),
            m.action_std,
            opt(m.lagrange_multiplier)
        ));
    }
    let csv_path = dir.join(CURVES_CSV);
    std::fs::write(&csv_path, csv).map_err(io_err(&csv_path))?;
    let run = read_run(dir)?;
    let task: TaskId = run.task.parse()?;
    let per_iter = run.config.steps_per_iteration() as f64;
    let ret: Vec<f64> = metrics
        .iter()
        .map(|m| m.episode_return.unwrap_or(f64::NAN))
        .collect();
    let cost: Vec<f64> = metrics
        .iter()
        .map(|m| m.episode_cost.unwrap_or(f64::NAN))
        .collect();
    let mut panels = vec![
        Panel {
            title: "episode return".into(),
            series: vec![Series {
                label: "return",
                color: "#1f77b4",
                dashed: false,
                values: &ret,
            }],
        },
        Panel {
            title: format!(
                "episode cost (steps over the {} velocity limit, of 1000)",
                task.spec().velocity_threshold
            ),
            series: vec![Series {
                label: "cost",
                color: "#d62728",
                dashed: false,
                values: &cost,
            }],
        },
    ];
    let limit: Vec<f64>;
    if let Some(l) = &run.config.lagrangian {
        limit = vec![l.cost_limit; cost.len()];
        panels[1].series.push(Series {
            label: "cost limit",
            color: "#555555",
            dashed: true,
            values: &limit,
        });
    }
    // Shielded runs: what the filter did and how well its online model predicts.
    let interventions: Vec<f64> = metrics
        .iter()
        .map(|m| m.intervention_rate.unwrap_or(f64::NAN))
        .collect();
    let model_error: Vec<f64> = metrics
        .iter()
        .map(|m| m.predictor_velocity_rmse.unwrap_or(f64::NAN))
        .collect();
    if run.config.shield.is_some() {
        panels.push(Panel {
            title: "shield: share of steps corrected; predictor's held-out velocity RMSE (m/s)"
                .into(),
            series: vec![
                Series {
                    label: "corrected",
                    color: "#2ca02c",
                    dashed: false,
                    values: &interventions,
                },
                Series {
                    label: "model RMSE",
                    color: "#9467bd",
                    dashed: true,
                    values: &model_error,
                },
            ],
        });
    }
    let path = dir.join(CURVES_FILE);
    let algo = if run.config.shield.is_some() {
        "MAPPO through the shield"
    } else if run.config.lagrangian.is_some() {
        "MAPPO-Lagrangian"
    } else {
        "MAPPO"
    };
    let axis = XAxis {
        name: "env steps",
        unit: "",
        start: metrics.first().map_or(per_iter, |m| m.env_steps as f64),
        step: per_iter,
        categorical: false,
    };
    write_panels_on(
        &path,
        &format!(
            "{algo} on {} ({}, seed {}); x axis: env steps",
            run.task, run.backend, run.seed
        ),
        &axis,
        &panels,
    )?;
    Ok(path)
}

/// Writes the learning curve as `<dir>/predictor_curve.csv` and `.svg` (training loss,
/// validation loss, validation velocity RMSE per epoch); returns the SVG path.
pub fn write_learning_curve(
    dir: &std::path::Path,
    curve: &[EpochStats],
) -> Result<std::path::PathBuf> {
    std::fs::create_dir_all(dir).map_err(|e| Error::Io {
        path: dir.to_path_buf(),
        source: e,
    })?;
    let mut csv = String::from("epoch,train_loss,val_loss,val_velocity_rmse,val_state_rmse\n");
    for e in curve {
        csv += &format!(
            "{},{},{},{},{}\n",
            e.epoch, e.train_loss, e.val_loss, e.val_velocity_rmse, e.val_state_rmse
        );
    }
    let csv_path = dir.join("predictor_curve.csv");
    std::fs::write(&csv_path, csv).map_err(|e| Error::Io {
        path: csv_path.clone(),
        source: e,
    })?;
    let col = |f: fn(&EpochStats) -> f64| curve.iter().map(f).collect::<Vec<f64>>();
    let (tl, vl, vv, vs) = (
        col(|e| e.train_loss.max(1e-12).log10()),
        col(|e| e.val_loss.max(1e-12).log10()),
        col(|e| e.val_velocity_rmse),
        col(|e| e.val_state_rmse),
    );
    let panels = [
        Panel {
            title: "log10 loss (normalised units)".into(),
            series: vec![
                Series {
                    label: "train",
                    color: "#1f77b4",
                    dashed: false,
                    values: &tl,
                },
                Series {
                    label: "validation",
                    color: "#d62728",
                    dashed: false,
                    values: &vl,
                },
            ],
        },
        Panel {
            title: "validation one-step RMSE, velocity (m/s)".into(),
            series: vec![Series {
                label: "velocity",
                color: "#2ca02c",
                dashed: false,
                values: &vv,
            }],
        },
        Panel {
            title: "validation one-step RMSE, state (raw units)".into(),
            series: vec![Series {
                label: "state",
                color: "#9467bd",
                dashed: false,
                values: &vs,
            }],
        },
    ];
    let axis = XAxis {
        name: "epoch",
        unit: "",
        start: 1.0,
        step: 1.0,
        categorical: false,
    };
    let svg = dir.join("predictor_curve.svg");
    write_panels_on(
        &svg,
        "Predictor: prediction error during training",
        &axis,
        &panels,
    )?;
    Ok(svg)
}
