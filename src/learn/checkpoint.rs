//! Checkpoints (`checkpoint.safetensors`: everything needed to resume bit for bit) and policies
//! (`policy.safetensors`: the actors and their input statistics, what evaluation and the MPC load).
//!
//! Tensors are flat f32 parameter vectors in dfdx's visiting order (layer by layer: weight as
//! out × in row-major, then bias; the actor's std parameter last), Adam moments beside them, and
//! f64 normaliser statistics. Metadata: `format`, `task`, `config` (the [`MappoConfig`] as JSON),
//! `backend`, and for checkpoints `progress` (the trainer's `TrainerProgress` as JSON).

use std::path::Path;

use super::config::MappoConfig;
use super::nets::{ActorNet, Dev, build_actor};
use super::normalize::RunningMeanStd;
use super::params::{param_count, read_params, write_params};
use super::tensorfile::{TensorFile, TensorFileWriter, checkpoint_error};
use super::trainer::{Trainer, TrainerProgress};
use crate::env::{EnvConfig, TaskId};
use crate::error::{Error, Result};

/// Version 2: the critics, their optimisers and λ are stored per part (`ValueHead`,
/// `LagrangeMultiplier`); version-1 checkpoints cannot be resumed.
pub const CHECKPOINT_FORMAT: &str = "deepsafempc.checkpoint/2";
/// Checkpoints of the earlier layout: their actors still load as a policy.
const CHECKPOINT_FORMAT_V1: &str = "deepsafempc.checkpoint/1";
/// The `format` metadata of a policy file.
pub const POLICY_FORMAT: &str = "deepsafempc.policy/1";
/// The checkpoint's file name inside a run directory.
pub const CHECKPOINT_FILE: &str = "checkpoint.safetensors";
/// The policy's file name inside a run directory (what `load_policy` looks for in a directory).
pub const POLICY_FILE: &str = "policy.safetensors";

fn json_err(path: &Path, what: &str, e: serde_json::Error) -> Error {
    checkpoint_error(path, format!("metadata '{what}' is not valid: {e}"))
}

fn write_policy_part<const O: usize, const A: usize>(
    w: &mut TensorFileWriter,
    actors: &[ActorNet<O, A>],
    obs_norm: &[RunningMeanStd],
    env: &EnvConfig,
    cfg: &MappoConfig,
) {
    for (i, (actor, norm)) in actors.iter().zip(obs_norm).enumerate() {
        let p = read_params(actor);
        w.f32(format!("actor.{i}"), &[p.len()], p);
        w.f64(format!("obs_norm.{i}.mean"), &[O], norm.mean.clone());
        w.f64(format!("obs_norm.{i}.var"), &[O], norm.var.clone());
    }
    w.meta("task", env.task.name());
    w.meta("n_agents", actors.len().to_string());
    w.meta("obs_dim", O.to_string());
    w.meta("action_dim", A.to_string());
    w.meta("backend", env.backend.name());
    // The whole environment (every physics setting), so that a policy names what it was trained on.
    w.meta(
        "env",
        serde_json::to_string(env).expect("env config serialises"),
    );
    w.meta(
        "config",
        serde_json::to_string(cfg).expect("config serialises"),
    );
}

impl<const O: usize, const A: usize, const S: usize> Trainer<O, A, S> {
    /// Writes `dir/checkpoint.safetensors` and `dir/policy.safetensors` (atomically each).
    pub fn save(&mut self, dir: &Path) -> Result<()> {
        self.sync_progress();
        let mut w = TensorFileWriter::default();
        write_policy_part(
            &mut w,
            &self.actors,
            &self.obs_norm,
            &self.env_config,
            &self.cfg,
        );
        for (i, adam) in self.progress.actor_adam.iter().enumerate() {
            w.f32(format!("actor.{i}.adam_m"), &[adam.m.len()], adam.m.clone());
            w.f32(format!("actor.{i}.adam_v"), &[adam.v.len()], adam.v.clone());
        }
        for head in std::iter::once(&self.critic).chain(self.cost_critic.as_ref()) {
            let (c, adam) = (read_params(&head.net), &head.state.adam);
            w.f32(head.name, &[c.len()], c);
            w.f32(
                format!("{}.adam_m", head.name),
                &[adam.m.len()],
                adam.m.clone(),
            );
            w.f32(
                format!("{}.adam_v", head.name),
                &[adam.v.len()],
                adam.v.clone(),
            );
        }
        w.f64("state_norm.mean", &[S], self.state_norm.mean.clone());
        w.f64("state_norm.var", &[S], self.state_norm.var.clone());
        w.meta("format", CHECKPOINT_FORMAT);
        w.meta(
            "progress",
            serde_json::to_string(&self.progress).expect("progress serialises"),
        );
        // The policy first: a kill between the two renames leaves a policy at least as new as
        // the checkpoint, and resuming from that checkpoint rewrites both.
        self.save_policy(dir)?;
        w.write_atomic(&dir.join(CHECKPOINT_FILE))
    }

    /// Writes the policy file (the actors and their input normalisers) into `dir`.
    pub fn save_policy(&self, dir: &Path) -> Result<()> {
        let mut p = TensorFileWriter::default();
        write_policy_part(
            &mut p,
            &self.actors,
            &self.obs_norm,
            &self.env_config,
            &self.cfg,
        );
        p.meta("format", POLICY_FORMAT);
        p.meta("iteration", self.progress.iteration.to_string());
        p.meta("env_steps", self.progress.env_steps.to_string());
        p.write_atomic(&dir.join(POLICY_FILE))
    }

    /// Restores everything `save` wrote. The trainer must have been built with the same task and
    /// configuration (checked).
    pub fn load(&mut self, dir: &Path) -> Result<()> {
        let path = dir.join(CHECKPOINT_FILE);
        let f = TensorFile::read(&path)?;
        match f.meta("format")? {
            CHECKPOINT_FORMAT => {}
            CHECKPOINT_FORMAT_V1 => {
                return Err(checkpoint_error(
                    &path,
                    "a version-1 checkpoint (before the trainer's critics and multiplier became their own parts): it cannot be resumed; its policy still loads",
                ));
            }
            _ => return Err(checkpoint_error(&path, "not a deepsafempc checkpoint")),
        }
        if f.meta("task")? != self.env_config.task.name() {
            return Err(checkpoint_error(
                &path,
                format!(
                    "checkpoint is for {}, not {}",
                    f.meta("task")?,
                    self.env_config.task.name()
                ),
            ));
        }
        let cfg: MappoConfig =
            serde_json::from_str(f.meta("config")?).map_err(|e| json_err(&path, "config", e))?;
        if cfg != self.cfg {
            return Err(checkpoint_error(
                &path,
                "the checkpoint's configuration differs from this run's",
            ));
        }
        // Checkpoints written before the environment was recorded have no `env`.
        if let Some(text) = f.meta_opt("env") {
            let env: EnvConfig =
                serde_json::from_str(text).map_err(|e| json_err(&path, "env", e))?;
            if env != self.env_config {
                return Err(checkpoint_error(
                    &path,
                    "the checkpoint's environment (physics settings) differs from this run's",
                ));
            }
        }
        let mut progress: TrainerProgress = serde_json::from_str(f.meta("progress")?)
            .map_err(|e| json_err(&path, "progress", e))?;
        let n_actor = param_count(&self.actors[0]);
        if progress.actor_adam.len() != self.n_agents()
            || progress.obs_norm_count.len() != self.n_agents()
        {
            return Err(checkpoint_error(&path, "agent count differs"));
        }
        if progress.cost_critic.is_some() != self.cost_critic.is_some()
            || progress.lagrange.is_some() != self.lagrange.is_some()
        {
            return Err(checkpoint_error(
                &path,
                "cost critic state does not match the configuration",
            ));
        }
        if progress.seed != self.progress.seed {
            return Err(checkpoint_error(
                &path,
                format!(
                    "checkpoint was trained with seed {}, this run has seed {}",
                    progress.seed, self.progress.seed
                ),
            ));
        }
        for i in 0..self.n_agents() {
            write_params(&mut self.actors[i], &f.f32(&format!("actor.{i}"), n_actor)?);
            progress.actor_adam[i].m = f.f32(&format!("actor.{i}.adam_m"), n_actor)?;
            progress.actor_adam[i].v = f.f32(&format!("actor.{i}.adam_v"), n_actor)?;
            self.obs_norm[i].mean = f.f64(&format!("obs_norm.{i}.mean"), O)?;
            self.obs_norm[i].var = f.f64(&format!("obs_norm.{i}.var"), O)?;
            self.obs_norm[i].count = progress.obs_norm_count[i];
        }
        let n_critic = param_count(&self.critic.net);
        let heads = std::iter::once((&mut self.critic, &mut progress.critic));
        let cost = self.cost_critic.as_mut().zip(progress.cost_critic.as_mut());
        for (head, state) in heads.chain(cost) {
            write_params(&mut head.net, &f.f32(head.name, n_critic)?);
            state.adam.m = f.f32(&format!("{}.adam_m", head.name), n_critic)?;
            state.adam.v = f.f32(&format!("{}.adam_v", head.name), n_critic)?;
        }
        self.state_norm.mean = f.f64("state_norm.mean", S)?;
        self.state_norm.var = f.f64("state_norm.var", S)?;
        self.state_norm.count = progress.state_norm_count;
        self.progress = progress;
        self.restore_progress();
        Ok(())
    }
}

/// The actors of a trained policy with their input statistics.
pub struct PolicyWeights<const O: usize, const A: usize> {
    /// The task the policy was trained on (its `task` metadata).
    pub task: TaskId,
    /// The training configuration (its `config` metadata): the std parameterisation and
    /// whether inputs are normalised.
    pub cfg: MappoConfig,
    /// One actor per agent.
    pub actors: Vec<ActorNet<O, A>>,
    /// Per agent: the observation statistics, applied when `cfg.normalize_inputs` is set.
    pub obs_norm: Vec<RunningMeanStd>,
    /// Training progress when saved (0 when unknown).
    pub env_steps: u64,
}

/// Reads a policy or checkpoint file (both hold the actors).
pub fn load_policy_weights<const O: usize, const A: usize>(
    dev: &Dev,
    path: &Path,
) -> Result<PolicyWeights<O, A>> {
    let f = TensorFile::read(path)?;
    let format = f.meta("format")?;
    if ![POLICY_FORMAT, CHECKPOINT_FORMAT, CHECKPOINT_FORMAT_V1].contains(&format) {
        return Err(checkpoint_error(path, format!("unknown format '{format}'")));
    }
    let task: TaskId = f.meta("task")?.parse()?;
    let cfg: MappoConfig =
        serde_json::from_str(f.meta("config")?).map_err(|e| json_err(path, "config", e))?;
    let n_agents: usize = f
        .meta("n_agents")?
        .parse()
        .map_err(|_| checkpoint_error(path, "n_agents is not a number"))?;
    // Built only to be overwritten by the file's values.
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let mut actors = Vec::new();
    let mut obs_norm = Vec::new();
    for i in 0..n_agents {
        let mut actor: ActorNet<O, A> = build_actor(dev, cfg.actor_gain, cfg.std, &mut rng);
        let n = param_count(&actor);
        write_params(&mut actor, &f.f32(&format!("actor.{i}"), n)?);
        actors.push(actor);
        let mut norm = RunningMeanStd::new(O);
        norm.mean = f.f64(&format!("obs_norm.{i}.mean"), O)?;
        norm.var = f.f64(&format!("obs_norm.{i}.var"), O)?;
        obs_norm.push(norm);
    }
    let env_steps = f
        .meta("env_steps")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    Ok(PolicyWeights {
        task,
        cfg,
        actors,
        obs_norm,
        env_steps,
    })
}

/// The task a policy or checkpoint file was trained on (to pick the network dimensions).
pub fn policy_task(path: &Path) -> Result<TaskId> {
    TensorFile::read(path)?.meta("task")?.parse()
}
