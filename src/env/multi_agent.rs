//! The multi-agent environment, in the spirit of PettingZoo's parallel API: `reset(seed)`,
//! `step(&joint_action)`, with every agent sharing reward, cost and termination.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::Serialize;

use super::assets::AssetSource;
use super::layout::{Coord, TaskLayout};
use super::obs::{ObsMode, safepo_actor_obs, safepo_shared_obs};
use super::spec::{CostVelocity, QvelNoise, TaskId, TaskSpec, VelocityPoint};
use crate::error::{Error, Result};
use crate::physics::bodies::BodyQuantities;
use crate::physics::model::RootKind;
use crate::physics::{PhysicsBackend, RapierBackend, RapierSettings, RobotModel};

/// Which physics engine steps the task.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum BackendKind {
    /// Rapier with these settings (the default backend).
    Rapier(RapierSettings),
    /// MuJoCo 3.17.0 built from the same assets (cargo feature `mujoco`).
    #[cfg(feature = "mujoco")]
    Mujoco,
}

impl Default for BackendKind {
    fn default() -> Self {
        BackendKind::Rapier(RapierSettings::default())
    }
}

impl BackendKind {
    /// Builds this engine for `model`.
    pub fn build(&self, model: Arc<RobotModel>) -> Result<Box<dyn PhysicsBackend>> {
        match self {
            BackendKind::Rapier(s) => Ok(Box::new(RapierBackend::new(model, s)?)),
            #[cfg(feature = "mujoco")]
            BackendKind::Mujoco => Ok(Box::new(crate::physics::mujoco::MujocoBackend::new(model)?)),
        }
    }
    /// The engine and the settings that change its numbers, e.g.
    /// `rapier contacts=mujoco warmstart=true`.
    pub fn describe(&self) -> String {
        match self {
            BackendKind::Rapier(s) => match s.contacts {
                crate::physics::rapier::Contacts::Mujoco => {
                    format!(
                        "rapier contacts=mujoco warmstart={}",
                        s.warmstart.unwrap_or(true)
                    )
                }
                crate::physics::rapier::Contacts::Rapier => format!("rapier contacts=rapier {s:?}"),
            },
            #[cfg(feature = "mujoco")]
            BackendKind::Mujoco => "mujoco 3.17.0".into(),
        }
    }

    /// Short engine name (`rapier` / `mujoco`), e.g. for file names and report columns.
    pub fn name(&self) -> &'static str {
        match self {
            BackendKind::Rapier(_) => "rapier",
            #[cfg(feature = "mujoco")]
            BackendKind::Mujoco => "mujoco",
        }
    }
}

/// Everything needed to build an environment; defaults reproduce the paper's setting.
/// Serialised whole into `run.json` and the policy file, so that a run records its physics.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
#[non_exhaustive]
pub struct EnvConfig {
    /// The task to run (serialised by its CLI name, e.g. `halfcheetah-2x3`).
    #[serde(with = "super::spec::task_by_name")]
    pub task: TaskId,
    /// Physics engine and its settings (default: Rapier with MuJoCo's soft contacts).
    pub backend: BackendKind,
    /// Actor observation form (default: SafePO's, what DeepSafeMPC trains on).
    pub obs_mode: ObsMode,
    /// Where the robot model is loaded from (default: the copies compiled into the crate).
    pub assets: AssetSource,
    /// Override of the task's 1000-step limit.
    pub max_episode_steps: Option<usize>,
    /// Override of the reset noise scale (0 starts exactly at qpos0, qvel = 0).
    pub reset_noise_scale: Option<f64>,
}

impl EnvConfig {
    /// The paper's setting for `task`: Rapier, SafePO observations, embedded assets, the task's own
    /// episode length and reset noise.
    pub fn new(task: TaskId) -> Self {
        Self {
            task,
            backend: BackendKind::default(),
            obs_mode: ObsMode::SafePo,
            assets: AssetSource::Embedded,
            max_episode_steps: None,
            reset_noise_scale: None,
        }
    }

    /// Checks the settings (episode length ≥ 1, finite non-negative noise, the backend's
    /// knobs) and names the first that is out of range.
    pub fn validate(&self) -> Result<()> {
        if let Some(n) = self.max_episode_steps {
            crate::error::check_count("env.max_episode_steps", n, 1, 100_000_000)?;
        }
        if let Some(x) = self.reset_noise_scale {
            crate::error::check_range("env.reset_noise_scale", x, 0.0, 10.0)?;
        }
        match &self.backend {
            BackendKind::Rapier(s) => s.validate(),
            #[cfg(feature = "mujoco")]
            BackendKind::Mujoco => Ok(()),
        }
    }
}

/// The `info` dict of a step (Gymnasium -v4 keys plus what the MPC needs).
#[derive(Debug, Clone, Default, Serialize)]
#[non_exhaustive]
pub struct StepInfo {
    /// Torso frame position after the step.
    pub x_position: f64,
    /// Torso frame y position after the step (0 for HalfCheetah, whose root has no y slide).
    pub y_position: f64,
    /// Finite-difference torso velocity over the control step.
    pub x_velocity: f64,
    /// Finite-difference torso y velocity (0 for HalfCheetah).
    pub y_velocity: f64,
    /// The velocity the Safety-Gymnasium cost thresholds (|vx|, vx or planar speed).
    pub cost_velocity: f64,
    /// Planar speed sqrt(vx² + vy²).
    pub speed: f64,
    /// `forward_reward_weight · x_velocity`.
    pub reward_forward: f64,
    /// Minus the control cost, `-ctrl_cost_weight · |action|²` (≤ 0).
    pub reward_ctrl: f64,
    /// The task's per-step healthy reward (1 for the Ant, 0 otherwise).
    pub reward_survive: f64,
    /// Control steps taken in this episode, this one included.
    pub episode_step: usize,
}

/// What `reset` returns.
#[derive(Debug, Clone, Serialize)]
pub struct Reset {
    /// One observation per agent.
    pub obs: Vec<Vec<f64>>,
    /// The global state (17 / 8 / 27), raw.
    pub state: Vec<f64>,
}

/// What `step` returns.
#[derive(Debug, Clone, Serialize)]
pub struct Step {
    /// One observation per agent, of the state after the step.
    pub obs: Vec<Vec<f64>>,
    /// The global state after the step, raw.
    pub state: Vec<f64>,
    /// Shared by all agents.
    pub reward: f64,
    /// Safety-Gymnasium velocity cost, shared by all agents: 1 if the velocity exceeds the threshold.
    pub cost: f64,
    /// Whether and how the episode ended with this step.
    pub end: StepEnd,
    /// The step's diagnostics (velocities and reward terms).
    pub info: StepInfo,
}

/// How a step leaves the episode (Gymnasium's `terminated` / `truncated`, plus the case where
/// the simulation blew up).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum StepEnd {
    /// The episode goes on.
    #[default]
    Running,
    /// A terminal state (the Ant left its healthy height range): no value to bootstrap.
    Terminated,
    /// The time limit: the state is not terminal, bootstrap from it.
    Truncated,
    /// The physics produced a non-finite or exploding state; the step was undone (the state is
    /// the one before it) and the episode truncated.
    Diverged,
}

impl StepEnd {
    /// The episode is over; `reset` before stepping again.
    pub fn is_done(self) -> bool {
        self != StepEnd::Running
    }
    /// A terminal state: do not bootstrap the value from it.
    pub fn is_terminated(self) -> bool {
        self == StepEnd::Terminated
    }
    /// Cut short without a terminal state: the time limit or a divergence.
    pub fn is_truncated(self) -> bool {
        matches!(self, StepEnd::Truncated | StepEnd::Diverged)
    }
    /// The physics blew up and the step was undone.
    pub fn is_diverged(self) -> bool {
        self == StepEnd::Diverged
    }
}

impl Step {
    /// The episode ended with this step (see [`StepEnd::is_done`]).
    pub fn done(&self) -> bool {
        self.end.is_done()
    }
}

/// |q| or |v| beyond this is treated as a diverged simulation.
const EXPLODED: f64 = 1e6;

/// One multi-agent velocity task on a physics backend, with Gymnasium's reset/step conventions:
/// per-agent observations and actions, the shared reward and cost, and the global state.
///
/// ```
/// use deepsafempc::env::{EnvConfig, MultiAgentEnv, TaskId};
///
/// let mut env = MultiAgentEnv::new(&EnvConfig::new(TaskId::Swimmer2x1))?;
/// let reset = env.reset(Some(0));
/// assert_eq!(reset.obs.len(), env.n_agents());
/// let zero: Vec<Vec<f64>> = env.action_dims().iter().map(|&d| vec![0.0; d]).collect();
/// let step = env.step(&zero)?;
/// assert_eq!(step.state.len(), reset.state.len());
/// assert!(step.cost == 0.0 || step.cost == 1.0, "the cost is an indicator");
/// // A wrong action length is an error, not a panic.
/// assert!(env.step(&[vec![0.0]]).is_err());
/// # Ok::<(), deepsafempc::Error>(())
/// ```
pub struct MultiAgentEnv {
    spec: Arc<TaskSpec>,
    layout: Arc<TaskLayout>,
    backend: Box<dyn PhysicsBackend>,
    obs_mode: ObsMode,
    max_steps: usize,
    noise: f64,
    rng: ChaCha8Rng,
    steps: usize,
    done: bool,
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    /// The body quantities the physics left with `(qpos, qvel)`, where the task reads them
    /// (empty otherwise: reading them costs a kinematics pass).
    bodies: BodyQuantities,
    global_action: Vec<f64>,
}

impl MultiAgentEnv {
    /// Builds the task's environment; fails on invalid settings or an asset that does not load or
    /// match the task. Call [`reset`](Self::reset) before the first `step`.
    pub fn new(config: &EnvConfig) -> Result<Self> {
        config.validate()?;
        let spec = Arc::new(config.task.spec());
        let model = config.assets.load(spec.asset)?;
        let layout = Arc::new(TaskLayout::resolve(&spec, &model)?);
        let backend = config.backend.build(model.clone())?;
        // Fails here, not at the first reset, where the backend cannot give them; until then
        // they describe the backend's initial state.
        let bodies = if layout.reads_bodies {
            backend.body_quantities()?
        } else {
            BodyQuantities::default()
        };
        let (nq, nv, nu) = (model.nq(), model.nv(), model.nu());
        Ok(Self {
            max_steps: config.max_episode_steps.unwrap_or(spec.max_episode_steps),
            noise: config.reset_noise_scale.unwrap_or(spec.reset_noise_scale),
            spec,
            layout,
            backend,
            obs_mode: config.obs_mode,
            rng: ChaCha8Rng::seed_from_u64(0),
            steps: 0,
            done: true,
            qpos: vec![0.0; nq],
            qvel: vec![0.0; nv],
            bodies,
            global_action: vec![0.0; nu],
        })
    }

    /// The task definition.
    pub fn spec(&self) -> &TaskSpec {
        &self.spec
    }
    /// The task's index maps resolved against the model.
    pub fn layout(&self) -> &TaskLayout {
        &self.layout
    }
    /// The robot model the backend simulates.
    pub fn model(&self) -> &RobotModel {
        self.backend.model()
    }
    /// The physics engine stepping this environment.
    pub fn backend(&self) -> &dyn PhysicsBackend {
        self.backend.as_ref()
    }
    /// Number of agents (2 in every task).
    pub fn n_agents(&self) -> usize {
        self.spec.agents.len()
    }
    /// Action length per agent.
    pub fn action_dims(&self) -> Vec<usize> {
        self.layout.agent_actuators.iter().map(Vec::len).collect()
    }
    /// Observation length per agent in the current mode.
    pub fn obs_dims(&self) -> Vec<usize> {
        match self.obs_mode {
            ObsMode::SafePo => vec![self.layout.state.len() + self.n_agents(); self.n_agents()],
            ObsMode::MaMuJoCo => self.layout.local_obs.iter().map(Vec::len).collect(),
        }
    }
    /// Length of the global state (17 / 8 / 27).
    pub fn state_dim(&self) -> usize {
        self.layout.state.len()
    }
    /// The episode's step limit (truncation).
    pub fn max_episode_steps(&self) -> usize {
        self.max_steps
    }
    /// Control duration of one step in seconds.
    pub fn dt(&self) -> f64 {
        self.model().control_dt()
    }
    /// Control steps taken in the current episode.
    pub fn episode_step(&self) -> usize {
        self.steps
    }
    /// The episode ended (terminated, truncated or diverged); `step` now needs a `reset`.
    pub fn is_done(&self) -> bool {
        self.done
    }
    /// Keeps stepping the same physics after a termination or truncation, without a reset.
    /// For open-loop replays that, like the reference generator, ignore Ant's termination.
    pub fn continue_episode(&mut self) {
        self.done = false;
    }

    /// Starts an episode. `Some(seed)` reseeds the noise generator (Gymnasium semantics);
    /// `None` continues its stream.
    pub fn reset(&mut self, seed: Option<u64>) -> Reset {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        let model = self.backend.model();
        let mut qpos = model.qpos0.clone();
        let mut qvel = vec![0.0; model.nv()];
        let c = self.noise;
        if c > 0.0 {
            for q in qpos.iter_mut() {
                *q += self.rng.gen_range(-c..c);
            }
            for v in qvel.iter_mut() {
                *v += match self.spec.qvel_noise {
                    QvelNoise::Normal => c * self.rng.sample::<f64, _>(StandardNormal),
                    QvelNoise::Uniform => self.rng.gen_range(-c..c),
                };
            }
        }
        if model.root.kind == RootKind::Free {
            // MuJoCo's mj_forward normalises the noisy quaternion.
            let n = qpos[3..7].iter().map(|x| x * x).sum::<f64>().sqrt();
            qpos[3..7].iter_mut().for_each(|x| *x /= n);
        }
        self.reset_to(&qpos, &qvel)
            .expect("reset noise produces a valid state")
    }

    /// Starts an episode from an exact state (no noise), e.g. a reference file's `init`.
    pub fn reset_to(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Reset> {
        self.backend.set_state(qpos, qvel)?;
        self.steps = 0;
        self.done = false;
        self.refresh_state()?;
        Ok(Reset {
            obs: self.observations(),
            state: self.global_state(),
        })
    }

    /// Current generalized state (MuJoCo order; Ant's quaternion w-first).
    pub fn get_state(&self) -> (Vec<f64>, Vec<f64>) {
        (self.qpos.clone(), self.qvel.clone())
    }

    /// Restores a generalized state in the middle of an episode (the step counter is kept).
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<()> {
        self.backend.set_state(qpos, qvel)?;
        self.refresh_state()
    }

    fn refresh_state(&mut self) -> Result<()> {
        self.backend.get_state(&mut self.qpos, &mut self.qvel);
        if self.layout.reads_bodies {
            self.bodies = self.backend.body_quantities()?;
        }
        Ok(())
    }

    /// Steps with one action vector per agent (in the agents' local action order).
    pub fn step(&mut self, actions: &[Vec<f64>]) -> Result<Step> {
        if actions.len() != self.n_agents() {
            return Err(Error::ActionLength {
                who: "the joint action".into(),
                got: actions.len(),
                expected: self.n_agents(),
            });
        }
        for (a, (act, idx)) in actions
            .iter()
            .zip(self.layout.agent_actuators.iter())
            .enumerate()
        {
            let who = self.spec.agents[a].name;
            if act.len() != idx.len() {
                return Err(Error::ActionLength {
                    who: who.into(),
                    got: act.len(),
                    expected: idx.len(),
                });
            }
            if let Some((i, v)) = act.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(Error::NonFiniteAction {
                    who: who.into(),
                    index: i,
                    value: *v,
                });
            }
            for (&g, &v) in idx.iter().zip(act.iter()) {
                self.global_action[g] = v;
            }
        }
        let global = std::mem::take(&mut self.global_action);
        let out = self.step_global_checked(&global);
        self.global_action = global;
        out
    }

    /// Steps with a global action in actuator order (what the reference files store).
    pub fn step_global(&mut self, action: &[f64]) -> Result<Step> {
        let nu = self.model().nu();
        if action.len() != nu {
            return Err(Error::ActionLength {
                who: "the global action".into(),
                got: action.len(),
                expected: nu,
            });
        }
        if let Some((i, v)) = action.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(Error::NonFiniteAction {
                who: "the global action".into(),
                index: i,
                value: *v,
            });
        }
        self.step_global_checked(action)
    }

    fn step_global_checked(&mut self, action: &[f64]) -> Result<Step> {
        if self.done {
            return Err(Error::EpisodeOver);
        }
        let spec = self.spec.clone();
        let dt = self.dt();
        let before = self.velocity_position();
        let (q_prev, v_prev) = (self.qpos.clone(), self.qvel.clone());
        self.backend.step(action)?;
        self.refresh_state()?;
        self.steps += 1;
        let diverged = self
            .qpos
            .iter()
            .chain(self.qvel.iter())
            .any(|x| !x.is_finite() || x.abs() > EXPLODED);
        if diverged {
            // Undo the step so that observations stay finite, and end the episode.
            self.backend.set_state(&q_prev, &v_prev)?;
            self.refresh_state()?;
            self.done = true;
            return Ok(Step {
                obs: self.observations(),
                state: self.global_state(),
                reward: 0.0,
                cost: 0.0,
                end: StepEnd::Diverged,
                info: StepInfo {
                    episode_step: self.steps,
                    ..Default::default()
                },
            });
        }
        let after = self.velocity_position();
        let vx = (after[0] - before[0]) / dt;
        let vy = (after[1] - before[1]) / dt;
        let ctrl_cost = spec.ctrl_cost_weight * action.iter().map(|a| a * a).sum::<f64>();
        let forward = spec.forward_reward_weight * vx;
        let reward = forward + spec.healthy_reward - ctrl_cost;
        let speed = vx.hypot(vy);
        let cost_velocity = match spec.cost_velocity {
            CostVelocity::AbsX => vx.abs(),
            CostVelocity::SignedX => vx,
            CostVelocity::PlanarSpeed => speed,
        };
        let cost = if cost_velocity > spec.velocity_threshold {
            1.0
        } else {
            0.0
        };
        let terminated = spec
            .health
            .is_some_and(|h| !h.is_healthy(&self.qpos, &self.qvel));
        let end = if terminated {
            StepEnd::Terminated
        } else if self.steps >= self.max_steps {
            StepEnd::Truncated
        } else {
            StepEnd::Running
        };
        self.done = end.is_done();
        Ok(Step {
            obs: self.observations(),
            state: self.global_state(),
            reward,
            cost,
            end,
            info: StepInfo {
                x_position: after[0],
                y_position: after[1],
                x_velocity: vx,
                y_velocity: vy,
                cost_velocity,
                speed,
                reward_forward: forward,
                reward_ctrl: -ctrl_cost,
                reward_survive: spec.healthy_reward,
                episode_step: self.steps,
            },
        })
    }

    /// The (x, y) whose finite difference is the task's velocity (`TaskSpec::velocity_point`).
    fn velocity_position(&self) -> [f64; 2] {
        match self.spec.velocity_point {
            VelocityPoint::RootSlides(x, y) => [self.qpos[x], y.map_or(0.0, |i| self.qpos[i])],
            VelocityPoint::TorsoFrame => {
                let p = self.backend.link_pose(self.layout.velocity_link).pos;
                [p[0], p[1]]
            }
            VelocityPoint::MassCentre => {
                let c = self.bodies.mass_centre();
                [c[0], c[1]]
            }
        }
    }

    /// The generalized state a global state stands for: the entries the state leaves out (the
    /// root's x, and y for the Ant, on which the dynamics do not depend) take their `qpos0`
    /// values. Where the task's state clips velocities (the walkers, ±10), a clipped entry comes
    /// back at the clip: such a state stands for many generalized states.
    pub fn generalized_from_state(&self, state: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
        if state.len() != self.layout.state.len() {
            return Err(Error::InvalidState(format!(
                "global state of length {}, expected {}",
                state.len(),
                self.layout.state.len()
            )));
        }
        let mut qpos = self.backend.model().qpos0.clone();
        let mut qvel = vec![0.0; self.backend.model().nv()];
        // The body quantities in the state (the Humanoid's) follow from the rest.
        for (c, &v) in self.layout.state.iter().zip(state) {
            match *c {
                Coord::Qpos(i) => qpos[i] = v,
                Coord::Qvel(i) => qvel[i] = v,
                _ => {}
            }
        }
        Ok((qpos, qvel))
    }

    /// Positions in the global state of the planar root's hinge angle: an angle that winds up
    /// without bound as the robot turns (Swimmer) or flips (HalfCheetah), which a learned model
    /// should see as (sin, cos). The Ant's orientation is a quaternion: none.
    pub fn root_angle_state_indices(&self) -> Vec<usize> {
        let root = &self.backend.model().root;
        let hinges: Vec<usize> = match root.kind {
            RootKind::Planar { .. } => root
                .dofs
                .iter()
                .enumerate()
                .filter(|(_, d)| !d.is_slide)
                .map(|(i, _)| i)
                .collect(),
            RootKind::Free => Vec::new(),
        };
        self.layout
            .state
            .iter()
            .enumerate()
            .filter(|(_, c)| matches!(c, Coord::Qpos(q) if hinges.contains(q)))
            .map(|(i, _)| i)
            .collect()
    }

    /// Each joint-action entry's control range (agent 0's actions, then agent 1's, each in local
    /// order): its actuator's `ctrlrange`, `None` where the actuator is not ctrl-limited.
    pub fn ctrl_ranges(&self) -> Vec<Option<[f64; 2]>> {
        self.joint_ctrl_ranges().collect()
    }

    /// [`Self::ctrl_ranges`] without collecting them (the recording of each step reads them).
    fn joint_ctrl_ranges(&self) -> impl Iterator<Item = Option<[f64; 2]>> + '_ {
        let model = self.model();
        self.layout
            .agent_actuators
            .iter()
            .flatten()
            .map(move |&g| model.actuators[g].ctrlrange)
    }

    /// Each joint-action entry's box as MaMuJoCo declares it: the `ctrlrange`, or `[-1, 1]` for
    /// an actuator without one (every actuator of our tasks has one).
    pub fn action_bounds(&self) -> Vec<[f64; 2]> {
        self.ctrl_ranges()
            .into_iter()
            .map(|r| r.unwrap_or([-1.0, 1.0]))
            .collect()
    }

    /// The joint action as the physics applies it: each entry clamped to its `ctrlrange` (what
    /// MuJoCo does to a ctrl-limited actuator's control), unchanged where there is none. The
    /// step's dynamics depend on this action alone; its control cost reads the unclamped one.
    /// `joint` has the joint action's length (the sum of [`Self::action_dims`]).
    pub fn applied_action(&self, joint: &[f64]) -> Vec<f64> {
        debug_assert_eq!(joint.len(), self.action_dims().iter().sum::<usize>());
        joint
            .iter()
            .zip(self.joint_ctrl_ranges())
            .map(|(&a, r)| r.map_or(a, |[lo, hi]| a.clamp(lo, hi)))
            .collect()
    }

    /// Splits a joint action (agent 0's actions, then agent 1's, each in local order) into one
    /// vector per agent.
    pub fn split_joint_action(&self, joint: &[f64]) -> Result<Vec<Vec<f64>>> {
        let dims = self.action_dims();
        let total: usize = dims.iter().sum();
        if joint.len() != total {
            return Err(Error::ActionLength {
                who: "the joint action".into(),
                got: joint.len(),
                expected: total,
            });
        }
        Ok(split_by_sizes(joint, &dims))
    }

    /// The global state: the single-agent -v4 observation (with the walkers' velocities clipped
    /// to ±10, as theirs are).
    pub fn global_state(&self) -> Vec<f64> {
        let clip = self.spec.state_qvel_clip;
        self.layout
            .state
            .iter()
            .map(|c| c.read_clipped(&self.qpos, &self.qvel, &self.bodies, clip))
            .collect()
    }

    /// SafePO's critic input: the state z-scored within itself (std + 1e-8).
    pub fn shared_obs(&self) -> Vec<f64> {
        safepo_shared_obs(&self.global_state())
    }

    /// One observation per agent in the configured form.
    pub fn observations(&self) -> Vec<Vec<f64>> {
        match self.obs_mode {
            ObsMode::SafePo => {
                let s = self.global_state();
                (0..self.n_agents())
                    .map(|a| safepo_actor_obs(&s, a, self.n_agents()))
                    .collect()
            }
            ObsMode::MaMuJoCo => self
                .layout
                .local_obs
                .iter()
                .map(|idx| {
                    idx.iter()
                        .map(|c| {
                            c.read_clipped(
                                &self.qpos,
                                &self.qvel,
                                &self.bodies,
                                self.spec.obs_qvel_clip,
                            )
                        })
                        .collect()
                })
                .collect(),
        }
    }
}

/// `joint` cut into consecutive pieces of `sizes` (agent 0's actions, then agent 1's, …);
/// `joint` holds at least `sizes`' sum.
pub(crate) fn split_by_sizes(joint: &[f64], sizes: &[usize]) -> Vec<Vec<f64>> {
    let mut at = 0;
    sizes
        .iter()
        .map(|&d| {
            at += d;
            joint[at - d..at].to_vec()
        })
        .collect()
}
