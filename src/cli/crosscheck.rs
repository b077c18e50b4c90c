use std::path::PathBuf;

use clap::Args;
use deepsafempc::env::TaskId;

use super::parse_task;

#[derive(Args, Debug)]
pub struct CrosscheckArgs {
    /// One task (default: one task per robot; partitions of a robot share its physics).
    #[arg(long, value_parser = parse_task)]
    pub task: Option<TaskId>,
    /// Folder for the SVG overlays (`crosscheck_<task>.svg`).
    #[arg(long, default_value = "out")]
    pub out_dir: PathBuf,
    /// Seed of the fresh random run (noisy reset and actions).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long)]
    pub json: bool,
}

#[cfg(not(feature = "mujoco"))]
pub fn run(_: CrosscheckArgs) -> anyhow::Result<()> {
    anyhow::bail!(
        "crosscheck needs the MuJoCo backend: run `make mujoco`, then `cargo run --release --features mujoco -- crosscheck`"
    )
}

#[cfg(feature = "mujoco")]
pub fn run(args: CrosscheckArgs) -> anyhow::Result<()> {
    imp::run(args)
}

#[cfg(feature = "mujoco")]
mod imp {
    use deepsafempc::env::{BackendKind, EnvConfig, MultiAgentEnv, Robot, TaskId};
    use deepsafempc::validate::crosscheck::compare_along;
    use deepsafempc::validate::refdata::default_refdata_dir;
    use deepsafempc::validate::reference::ReferenceRun;
    use deepsafempc::validate::rollout::{RolloutSteps, replay};
    use deepsafempc::viz::plot::{Panel, Series, write_panels};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use serde::Serialize;

    use super::CrosscheckArgs;

    #[derive(Serialize)]
    struct Row {
        task: &'static str,
        run: String,
        steps: usize,
        max_qpos_err_20: f64,
        max_qpos_err_100: f64,
        x_end_rapier: f64,
        x_end_mujoco: f64,
        mean_speed_rapier: f64,
        mean_speed_mujoco: f64,
        cost_rate_rapier: f64,
        cost_rate_mujoco: f64,
        /// Zero-action run only: final root height (HalfCheetah qpos[1], Ant qpos[2]).
        rest_height_rapier: Option<f64>,
        rest_height_mujoco: Option<f64>,
    }

    /// (name, init qpos, init qvel, global actions).
    type Run = (String, Vec<f64>, Vec<f64>, Vec<Vec<f64>>);

    fn mean(v: &[f64]) -> f64 {
        v.iter().sum::<f64>() / v.len().max(1) as f64
    }

    fn max_err(a: &RolloutSteps, b: &RolloutSteps, n: usize) -> f64 {
        (0..n.min(a.qpos.len()).min(b.qpos.len()))
            .flat_map(|k| a.qpos[k].iter().zip(&b.qpos[k]).map(|(x, y)| (x - y).abs()))
            .fold(0.0, f64::max)
    }

    pub fn run(args: CrosscheckArgs) -> anyhow::Result<()> {
        let refdata = default_refdata_dir();
        std::fs::create_dir_all(&args.out_dir)?;
        let tasks: Vec<TaskId> = args
            .task
            .map(|t| vec![t])
            .unwrap_or_else(TaskId::one_per_robot);
        let mut rows = Vec::new();
        let mut step_rows = Vec::new();
        for task in tasks {
            let mut rapier = MultiAgentEnv::new(&EnvConfig::new(task))?;
            let mut cfg = EnvConfig::new(task);
            cfg.backend = BackendKind::Mujoco;
            let mut mujoco = MultiAgentEnv::new(&cfg)?;
            let nu = rapier.model().nu();
            let mut runs: Vec<Run> = Vec::new();
            for kind in ["zero", "sine", "random"] {
                let r = ReferenceRun::load(
                    refdata.join(format!("mujoco_3_17/{}_{kind}.json", task.refdata_stem())),
                )?;
                runs.push((kind.to_string(), r.init.qpos, r.init.qvel, r.actions));
            }
            rapier.reset(Some(args.seed));
            let (q0, v0) = rapier.get_state();
            let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
            let acts = (0..1000)
                .map(|_| (0..nu).map(|_| rng.gen_range(-1.0..1.0)).collect())
                .collect();
            runs.push((format!("fresh (seed {})", args.seed), q0, v0, acts));
            let z = match task.robot() {
                Robot::HalfCheetah | Robot::Hopper | Robot::Walker2d => Some(1),
                Robot::Ant | Robot::Humanoid => Some(2),
                Robot::Swimmer => None,
            };
            for (name, q, v, a) in &runs {
                step_rows.push((task.name(), name.clone(), compare_along(task, q, v, a)?));
                let ra = replay(&mut rapier, q, v, a)?;
                let mj = replay(&mut mujoco, q, v, a)?;
                let speed = |s: &RolloutSteps| {
                    mean(
                        &s.x_velocity
                            .iter()
                            .zip(&s.y_velocity)
                            .map(|(x, y)| x.hypot(*y))
                            .collect::<Vec<_>>(),
                    )
                };
                let rate = |s: &RolloutSteps| mean(&s.cost);
                let last = |s: &RolloutSteps, i: usize| s.qpos.last().map_or(f64::NAN, |q| q[i]);
                if name == "sine" {
                    let svg = args
                        .out_dir
                        .join(format!("crosscheck_{}.svg", task.refdata_stem()));
                    overlay(&svg, task, rapier.dt(), &ra, &mj)?;
                }
                rows.push(Row {
                    task: task.name(),
                    run: name.clone(),
                    steps: ra.qpos.len().min(mj.qpos.len()),
                    max_qpos_err_20: max_err(&ra, &mj, 20),
                    max_qpos_err_100: max_err(&ra, &mj, 100),
                    x_end_rapier: last(&ra, 0),
                    x_end_mujoco: last(&mj, 0),
                    mean_speed_rapier: speed(&ra),
                    mean_speed_mujoco: speed(&mj),
                    cost_rate_rapier: rate(&ra),
                    cost_rate_mujoco: rate(&mj),
                    rest_height_rapier: z.filter(|_| name == "zero").map(|i| last(&ra, i)),
                    rest_height_mujoco: z.filter(|_| name == "zero").map(|i| last(&mj, i)),
                });
            }
        }
        if args.json {
            crate::cli::machine::print_measured(serde_json::json!({
                "runs": rows,
                "same_state_steps": step_rows
                    .iter()
                    .map(|(t, r, c)| serde_json::json!({ "task": t, "run": r, "comparison": c }))
                    .collect::<Vec<_>>(),
            }))?;
            return Ok(());
        }
        println!(
            "{:<16} {:<16} {:>9} {:>9} {:>17} {:>15} {:>13} {:>15}",
            "task",
            "run",
            "err@20",
            "err@100",
            "x end (R / M)",
            "speed (R / M)",
            "cost (R / M)",
            "rest z (R / M)"
        );
        for r in &rows {
            let rest = match (r.rest_height_rapier, r.rest_height_mujoco) {
                (Some(a), Some(b)) => format!("{a:.3} / {b:.3}"),
                _ => "-".into(),
            };
            println!(
                "{:<16} {:<16} {:>9.4} {:>9.4} {:>8.2} / {:>6.2} {:>6.3} / {:>6.3} {:>5.3} / {:>5.3} {:>15}",
                r.task,
                r.run,
                r.max_qpos_err_20,
                r.max_qpos_err_100,
                r.x_end_rapier,
                r.x_end_mujoco,
                r.mean_speed_rapier,
                r.mean_speed_mujoco,
                r.cost_rate_rapier,
                r.cost_rate_mujoco,
                rest
            );
        }
        println!(
            "\nFrom MuJoCo's state at every control step (contacts at the state, state one step later):"
        );
        println!(
            "{:<16} {:<16} {:>6} {:>9} {:>8} {:>10} {:>10} {:>10} {:>10} {:>10}",
            "task",
            "run",
            "steps",
            "count≠",
            "contacts",
            "Δ depth",
            "Δ normal",
            "Δ friction",
            "Δ qpos",
            "Δ qvel"
        );
        for (t, r, c) in &step_rows {
            println!(
                "{:<16} {:<16} {:>6} {:>9} {:>8.2} {:>10.1e} {:>10.1e} {:>10.1e} {:>10.1e} {:>10.1e}",
                t,
                r,
                c.steps,
                c.contact_count_mismatches,
                c.mean_active_contacts,
                c.max_penetration_err,
                c.max_normal_force_rel_err,
                c.max_friction_force_rel_err,
                c.max_qpos_err,
                c.max_qvel_err
            );
        }
        println!(
            "SVG overlays of the sine runs in {}",
            args.out_dir.display()
        );
        Ok(())
    }

    /// Root position and the first two hinge angles over time, Rapier solid, MuJoCo dashed.
    fn overlay(
        path: &std::path::Path,
        task: TaskId,
        dt: f64,
        ra: &RolloutSteps,
        mj: &RolloutSteps,
    ) -> anyhow::Result<()> {
        let col = |s: &RolloutSteps, i: usize| s.qpos.iter().map(|q| q[i]).collect::<Vec<f64>>();
        let (second, hinge0) = match task.robot() {
            Robot::HalfCheetah | Robot::Hopper | Robot::Walker2d => ((1, "root z (qpos[1])"), 3),
            Robot::Swimmer => ((1, "root y (qpos[1])"), 3),
            Robot::Ant | Robot::Humanoid => ((2, "torso z (qpos[2])"), 7),
        };
        let cols: Vec<(String, Vec<f64>, Vec<f64>)> = [
            (0, "root x (qpos[0])".to_string()),
            (second.0, second.1.to_string()),
            (hinge0, format!("hinge qpos[{hinge0}]")),
            (hinge0 + 1, format!("hinge qpos[{}]", hinge0 + 1)),
        ]
        .into_iter()
        .map(|(i, t)| (t, col(ra, i), col(mj, i)))
        .collect();
        let panels: Vec<Panel> = cols
            .iter()
            .map(|(t, a, b)| Panel {
                title: t.clone(),
                series: vec![
                    Series {
                        label: "rapier",
                        color: "#c0703a",
                        dashed: false,
                        values: a,
                    },
                    Series {
                        label: "mujoco",
                        color: "#2a6fb0",
                        dashed: true,
                        values: b,
                    },
                ],
            })
            .collect();
        write_panels(
            path,
            &format!("{task}: sine gait, Rapier vs MuJoCo 3.17 (same assets, same start)"),
            dt,
            &panels,
        )?;
        Ok(())
    }
}
