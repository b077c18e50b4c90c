//! `deepsafempc._core`: the native half of the Python package. Thin: it converts numbers and
//! errors and releases the GIL while Rust steps; the PettingZoo / Gymnasium classes are written in
//! Python on top of it (`pysrc/deepsafempc`), so that they follow those projects' conventions
//! exactly.
//!
//! Every error of the library arrives in Python as `deepsafempc.DeepSafeMpcError` (a
//! `ValueError`) carrying the library's message; nothing here panics on user input.

use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};

use deepsafempc::env::{BackendKind, EnvConfig, MultiAgentEnv, ObsMode, Step, TaskId, VecEnv};
use deepsafempc::learn::{JointPolicy, Predictor, load_policy};
use deepsafempc::mpc::MpcMode;
use deepsafempc::physics::RapierSettings;
use deepsafempc::physics::rapier::Contacts;
use deepsafempc::safe::shield::{DEFAULT_COST_LIMIT, SETTINGS_FILE, read_settings};
use deepsafempc::safe::{LearnedDynamics, SafetyFilter, StatePolicy};
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray3};
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

create_exception!(
    _core,
    DeepSafeMpcError,
    PyValueError,
    "An error of the deepsafempc library (bad input, a damaged file, a failed solve)."
);

fn lib_err(e: deepsafempc::Error) -> PyErr {
    DeepSafeMpcError::new_err(e.to_string())
}

fn bad(msg: String) -> PyErr {
    DeepSafeMpcError::new_err(msg)
}

fn locked<T>(m: &Mutex<T>) -> PyResult<MutexGuard<'_, T>> {
    m.lock()
        .map_err(|_| bad("an earlier call failed inside this object; make a new one".into()))
}

/// The env configuration from the Python-side names.
fn config(
    task: &str,
    backend: &str,
    contacts: &str,
    obs: &str,
    max_steps: usize,
) -> PyResult<EnvConfig> {
    let task: TaskId = task.parse().map_err(lib_err)?;
    let mut c = EnvConfig::new(task);
    c.backend = match backend {
        "rapier" => {
            let mut s = RapierSettings::default();
            s.contacts = match contacts {
                "mujoco" => Contacts::Mujoco,
                "rapier" => Contacts::Rapier,
                other => {
                    return Err(bad(format!(
                        "unknown contacts {other:?}: expected \"mujoco\" (MuJoCo's soft constraints) or \"rapier\""
                    )));
                }
            };
            BackendKind::Rapier(s)
        }
        "mujoco" => {
            return Err(bad(
                "backend \"mujoco\": this wheel is built without the MuJoCo backend (use \"rapier\", whose contacts=\"mujoco\" tracks MuJoCo 3.17)".into(),
            ));
        }
        other => {
            return Err(bad(format!(
                "unknown backend {other:?}: expected \"rapier\""
            )));
        }
    };
    c.obs_mode = match obs {
        "safepo" => ObsMode::SafePo,
        "local" | "mamujoco" => ObsMode::MaMuJoCo,
        other => {
            return Err(bad(format!(
                "unknown obs {other:?}: expected \"safepo\" (global state + agent id) or \"local\" (MaMuJoCo obsk=1)"
            )));
        }
    };
    c.max_episode_steps = Some(max_steps);
    c.validate().map_err(lib_err)?;
    Ok(c)
}

fn finite(what: &str, v: &[f64]) -> PyResult<()> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(bad(format!("{what}[{i}] is {}, not a finite number", v[i]))),
        None => Ok(()),
    }
}

fn info_dict<'py>(py: Python<'py>, s: &Step) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let i = &s.info;
    d.set_item("cost", s.cost)?;
    d.set_item("x_position", i.x_position)?;
    d.set_item("y_position", i.y_position)?;
    d.set_item("x_velocity", i.x_velocity)?;
    d.set_item("y_velocity", i.y_velocity)?;
    d.set_item("cost_velocity", i.cost_velocity)?;
    d.set_item("speed", i.speed)?;
    d.set_item("reward_forward", i.reward_forward)?;
    d.set_item("reward_ctrl", i.reward_ctrl)?;
    d.set_item("reward_survive", i.reward_survive)?;
    d.set_item("episode_step", i.episode_step)?;
    d.set_item("diverged", s.end.is_diverged())?;
    Ok(d)
}

type Pair<'py, A, B> = (Bound<'py, A>, Bound<'py, B>);

type ObsState<'py> = (Vec<Bound<'py, PyArray1<f64>>>, Bound<'py, PyArray1<f64>>);

fn obs_state<'py>(py: Python<'py>, obs: &[Vec<f64>], state: &[f64]) -> ObsState<'py> {
    (
        obs.iter().map(|o| PyArray1::from_slice(py, o)).collect(),
        PyArray1::from_slice(py, state),
    )
}

/// What every env exposes about its task.
fn describe<'py>(py: Python<'py>, env: &MultiAgentEnv) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let spec = env.spec();
    let agents: Vec<&str> = spec.agents.iter().map(|a| a.name).collect();
    // Each agent's action bounds: its actuators' ctrlrange (MultiAgentEnv::action_bounds).
    let joint_bounds = env.action_bounds();
    let mut rest = joint_bounds.as_slice();
    let bounds: Vec<(Vec<f64>, Vec<f64>)> = env
        .action_dims()
        .into_iter()
        .map(|d| {
            let (mine, after) = rest.split_at(d);
            rest = after;
            (
                mine.iter().map(|b| b[0]).collect(),
                mine.iter().map(|b| b[1]).collect(),
            )
        })
        .collect();
    let actuators: Vec<Vec<&str>> = env
        .layout()
        .agent_actuators
        .iter()
        .map(|acts| {
            acts.iter()
                .map(|&g| env.model().actuators[g].name.as_str())
                .collect()
        })
        .collect();
    d.set_item("agent_actuators", actuators)?;
    // What each entry of an agent's local (MaMuJoCo) observation and of the state is, in the
    // reference data's notation: `q3` = qpos[3], `v2` = qvel[2], `cinert4.7` = cinert[4][7],
    // `cvel…`, `cfrc_ext…`, `a5` = qfrc_actuator[5].
    let tags = |coords: &[deepsafempc::env::Coord]| -> Vec<String> {
        coords.iter().map(|c| c.tag()).collect()
    };
    let local: Vec<Vec<String>> = env.layout().local_obs.iter().map(|o| tags(o)).collect();
    d.set_item("local_obs_tags", local)?;
    d.set_item("state_tags", tags(&env.layout().state))?;
    d.set_item("task", env.spec().id.to_string())?;
    d.set_item("agents", agents)?;
    d.set_item("obs_dims", env.obs_dims())?;
    d.set_item("action_dims", env.action_dims())?;
    d.set_item("action_bounds", bounds)?;
    d.set_item("state_dim", env.state_dim())?;
    d.set_item("max_steps", env.max_episode_steps())?;
    d.set_item("dt", env.dt())?;
    let (qpos, qvel) = env.get_state();
    d.set_item("nq", qpos.len())?;
    d.set_item("nv", qvel.len())?;
    d.set_item("cost_limit", DEFAULT_COST_LIMIT)?;
    Ok(d)
}

/// One env of a task: per-agent float64 observations, the global state, the step's reward and cost.
#[pyclass(module = "deepsafempc._core")]
struct Env {
    inner: Mutex<MultiAgentEnv>,
}

#[pymethods]
impl Env {
    #[new]
    #[pyo3(signature = (task, backend = "rapier", contacts = "mujoco", obs = "safepo", max_steps = 1000))]
    fn new(
        task: &str,
        backend: &str,
        contacts: &str,
        obs: &str,
        max_steps: usize,
    ) -> PyResult<Self> {
        let env = MultiAgentEnv::new(&config(task, backend, contacts, obs, max_steps)?)
            .map_err(lib_err)?;
        Ok(Self {
            inner: Mutex::new(env),
        })
    }

    /// Task facts: agents, observation / action sizes and bounds, state size, dt, nq, nv.
    fn describe<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let env = locked(&self.inner)?;
        describe(py, &env)
    }

    /// Starts an episode; `seed=None` draws the reset noise from the env's own generator.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&self, py: Python<'py>, seed: Option<u64>) -> PyResult<ObsState<'py>> {
        let r = locked(&self.inner)?.reset(seed);
        Ok(obs_state(py, &r.obs, &r.state))
    }

    /// One step with one action per agent; returns
    /// `(obs, state, reward, cost, terminated, truncated, info)`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: Vec<Vec<f64>>,
    ) -> PyResult<(
        Vec<Bound<'py, PyArray1<f64>>>,
        Bound<'py, PyArray1<f64>>,
        f64,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        let mut env = locked(&self.inner)?;
        if env.is_done() {
            return Err(bad(
                "the episode has ended: call reset() before stepping again".into(),
            ));
        }
        let s = env.step(&actions).map_err(lib_err)?;
        let (obs, state) = obs_state(py, &s.obs, &s.state);
        // A diverged simulation ends the episode as a termination (its info says so).
        let terminated = s.end.is_terminated() || s.end.is_diverged();
        Ok((
            obs,
            state,
            s.reward,
            s.cost,
            terminated,
            s.end.is_truncated(),
            info_dict(py, &s)?,
        ))
    }

    /// The generalized coordinates and velocities (MuJoCo's qpos, qvel).
    fn get_state<'py>(&self, py: Python<'py>) -> PyResult<Pair<'py, PyArray1<f64>, PyArray1<f64>>> {
        let (q, v) = locked(&self.inner)?.get_state();
        Ok((PyArray1::from_vec(py, q), PyArray1::from_vec(py, v)))
    }

    /// The current state as an RGB image, `(height, width, 3)` uint8: what
    /// `render_mode="rgb_array"` returns (`deepsafempc::viz::render::rgb_frame`).
    #[pyo3(signature = (width = 480, height = 240))]
    fn render_rgb<'py>(
        &self,
        py: Python<'py>,
        width: usize,
        height: usize,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let env = locked(&self.inner)?;
        let rgb = deepsafempc::viz::render::rgb_frame(&env, (width, height)).map_err(lib_err)?;
        let image = Array3::from_shape_vec((height, width, 3), rgb)
            .map_err(|e| bad(format!("frame shape: {e}")))?;
        Ok(image.into_pyarray(py))
    }

    /// Sets qpos and qvel (as MuJoCo's `set_state`); returns the new `(obs, state)`.
    fn set_state<'py>(
        &self,
        py: Python<'py>,
        qpos: Vec<f64>,
        qvel: Vec<f64>,
    ) -> PyResult<ObsState<'py>> {
        finite("qpos", &qpos)?;
        finite("qvel", &qvel)?;
        let mut env = locked(&self.inner)?;
        env.set_state(&qpos, &qvel).map_err(lib_err)?;
        Ok(obs_state(py, &env.observations(), &env.global_state()))
    }
}

/// `num_envs` copies of a task stepped in parallel in Rust (rayon), with autoreset: the
/// throughput path. Arrays in and out, float32 observations.
#[pyclass(module = "deepsafempc._core")]
struct VectorEnv {
    inner: Mutex<VecEnv>,
    n: usize,
    agents: usize,
    /// The widest agent's observation and action (the batch's last axis).
    obs_dim: usize,
    act_dim: usize,
    /// Each agent's own action size (entries beyond it are ignored).
    act_dims: Vec<usize>,
    state_dim: usize,
    describe_env: Mutex<MultiAgentEnv>,
}

/// Stacks per-env, per-agent vectors into an `(n, agents, dim)` float32 array, an agent's
/// vector shorter than `dim` (agents of unequal sizes, the Humanoid's) padded with zeros.
fn stack3<'py>(py: Python<'py>, rows: &[&[Vec<f64>]], dim: usize) -> Bound<'py, PyArray3<f32>> {
    let agents = rows.first().map_or(0, |r| r.len());
    let flat: Vec<f32> = rows
        .iter()
        .flat_map(|r| {
            r.iter().flat_map(|o| {
                o.iter()
                    .map(|&x| x as f32)
                    .chain(std::iter::repeat_n(0.0, dim - o.len()))
            })
        })
        .collect();
    Array3::from_shape_vec((rows.len(), agents, dim), flat)
        .expect("every env has the same agents and sizes")
        .into_pyarray(py)
}

fn stack2<'py>(py: Python<'py>, rows: &[&[f64]], dim: usize) -> Bound<'py, PyArray2<f32>> {
    let flat: Vec<f32> = rows
        .iter()
        .flat_map(|r| r.iter().map(|&x| x as f32))
        .collect();
    Array2::from_shape_vec((rows.len(), dim), flat)
        .expect("every env has the same state size")
        .into_pyarray(py)
}

type VecStepOut<'py> = (
    Bound<'py, PyArray3<f32>>,
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray3<f32>>,
);

#[pymethods]
impl VectorEnv {
    #[new]
    #[pyo3(signature = (task, num_envs, backend = "rapier", contacts = "mujoco", obs = "safepo", max_steps = 1000))]
    fn new(
        task: &str,
        num_envs: usize,
        backend: &str,
        contacts: &str,
        obs: &str,
        max_steps: usize,
    ) -> PyResult<Self> {
        if !(1..=65_536).contains(&num_envs) {
            return Err(bad(format!("num_envs = {num_envs}: expected 1 ..= 65536")));
        }
        let cfg = config(task, backend, contacts, obs, max_steps)?;
        let one = MultiAgentEnv::new(&cfg).map_err(lib_err)?;
        // Agents of unequal sizes (the Humanoid's 9 and 8 actuators) share the batch's widest
        // shape: their observations padded with zeros, their actions read up to their size.
        let obs_dims = one.obs_dims();
        let act_dims = one.action_dims();
        Ok(Self {
            inner: Mutex::new(VecEnv::new(&cfg, num_envs).map_err(lib_err)?),
            n: num_envs,
            agents: obs_dims.len(),
            obs_dim: obs_dims.iter().copied().max().unwrap_or(0),
            act_dim: act_dims.iter().copied().max().unwrap_or(0),
            act_dims,
            state_dim: one.state_dim(),
            describe_env: Mutex::new(one),
        })
    }

    fn describe<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let env = locked(&self.describe_env)?;
        let d = describe(py, &env)?;
        d.set_item("num_envs", self.n)?;
        Ok(d)
    }

    /// Resets every env, env `i` with `seed + 1000·i`; returns `(obs, state)` arrays.
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: u64,
    ) -> PyResult<Pair<'py, PyArray3<f32>, PyArray2<f32>>> {
        let resets = locked(&self.inner)?.reset(seed);
        let obs: Vec<&[Vec<f64>]> = resets.iter().map(|r| r.obs.as_slice()).collect();
        let st: Vec<&[f64]> = resets.iter().map(|r| r.state.as_slice()).collect();
        Ok((
            stack3(py, &obs, self.obs_dim),
            stack2(py, &st, self.state_dim),
        ))
    }

    /// Steps every env with `actions[i, agent, :]`; returns `(obs, state, rewards, costs,
    /// terminations, truncations, final_obs)`. Where an episode ended, `obs`/`state` are the
    /// next episode's first and `final_obs` the last of the ended one (elsewhere equal to `obs`).
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: PyReadonlyArray3<'py, f32>,
    ) -> PyResult<VecStepOut<'py>> {
        let a = actions.as_array();
        let want = (self.n, self.agents, self.act_dim);
        if a.dim() != want {
            return Err(bad(format!(
                "actions have shape {:?}; expected (num_envs, agents, action_dim) = {want:?}",
                a.dim()
            )));
        }
        if let Some(((i, j, k), v)) = a.indexed_iter().find(|(_, v)| !v.is_finite()) {
            return Err(bad(format!(
                "actions[{i}, {j}, {k}] is {v}, not a finite number"
            )));
        }
        let acts: Vec<Vec<Vec<f64>>> = a
            .outer_iter()
            .map(|env| {
                env.outer_iter()
                    .zip(&self.act_dims)
                    .map(|(ag, &d)| ag.iter().take(d).map(|&x| x as f64).collect())
                    .collect()
            })
            .collect();
        let steps = py.detach(|| locked(&self.inner)?.step(&acts).map_err(lib_err))?;
        let next_obs: Vec<&[Vec<f64>]> = steps
            .iter()
            .map(|s| {
                s.next_episode
                    .as_ref()
                    .map_or(s.step.obs.as_slice(), |r| r.obs.as_slice())
            })
            .collect();
        let next_state: Vec<&[f64]> = steps
            .iter()
            .map(|s| {
                s.next_episode
                    .as_ref()
                    .map_or(s.step.state.as_slice(), |r| r.state.as_slice())
            })
            .collect();
        let final_obs: Vec<&[Vec<f64>]> = steps.iter().map(|s| s.step.obs.as_slice()).collect();
        let rewards: Vec<f64> = steps.iter().map(|s| s.step.reward).collect();
        let costs: Vec<f64> = steps.iter().map(|s| s.step.cost).collect();
        let term: Vec<bool> = steps
            .iter()
            .map(|s| s.step.end.is_terminated() || s.step.end.is_diverged())
            .collect();
        let trunc: Vec<bool> = steps.iter().map(|s| s.step.end.is_truncated()).collect();
        Ok((
            stack3(py, &next_obs, self.obs_dim),
            stack2(py, &next_state, self.state_dim),
            PyArray1::from_vec(py, rewards),
            PyArray1::from_vec(py, costs),
            PyArray1::from_vec(py, term),
            PyArray1::from_vec(py, trunc),
            stack3(py, &final_obs, self.obs_dim),
        ))
    }
}

/// A shipped (or trained) MAPPO policy: deterministic mean actions.
#[pyclass(module = "deepsafempc._core")]
struct Policy {
    inner: Mutex<Box<dyn JointPolicy>>,
    n_agents: usize,
}

#[pymethods]
impl Policy {
    /// The task the policy was trained on.
    #[getter]
    fn task(&self) -> PyResult<String> {
        Ok(locked(&self.inner)?.task().to_string())
    }

    /// One action per agent from one float64 observation per agent.
    fn act<'py>(
        &self,
        py: Python<'py>,
        obs: Vec<Vec<f64>>,
    ) -> PyResult<Vec<Bound<'py, PyArray1<f64>>>> {
        for (i, o) in obs.iter().enumerate() {
            finite(&format!("observation of agent {i}"), o)?;
        }
        let acts = locked(&self.inner)?.act(&obs).map_err(lib_err)?;
        Ok(acts.iter().map(|a| PyArray1::from_slice(py, a)).collect())
    }

    /// The joint action (agent 0's, then agent 1's) from the global state, through the SafePO
    /// observation the policy was trained on: exactly what the Rust evaluation computes.
    fn act_state<'py>(
        &self,
        py: Python<'py>,
        state: Vec<f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        finite("state", &state)?;
        let p = locked(&self.inner)?;
        let mut sp = StatePolicy::deterministic(p.as_ref(), self.n_agents);
        Ok(PyArray1::from_vec(
            py,
            sp.joint_action(&state).map_err(lib_err)?,
        ))
    }
}

/// Loads `policy.safetensors` from a policy folder (or the file itself).
#[pyfunction]
fn load_policy_folder(folder: PathBuf) -> PyResult<Policy> {
    let p = load_policy(&folder).map_err(lib_err)?;
    let n_agents = p.task().spec().agents.len();
    Ok(Policy {
        inner: Mutex::new(p),
        n_agents,
    })
}

/// The safety filter of a policy folder: its predictor as the model, its `mpc_settings.json`,
/// its policy as the plan's reference over the horizon, the episode's cost budget.
#[pyclass(module = "deepsafempc._core")]
struct Shield {
    filter: Mutex<SafetyFilter>,
    policy: Mutex<Box<dyn JointPolicy>>,
    n_agents: usize,
    state_dim: usize,
}

#[pymethods]
impl Shield {
    #[new]
    #[pyo3(signature = (folder, cost_limit = DEFAULT_COST_LIMIT, max_steps = 1000))]
    fn new(folder: PathBuf, cost_limit: f64, max_steps: usize) -> PyResult<Self> {
        let policy = load_policy(&folder).map_err(lib_err)?;
        let predictor = Predictor::load(&folder).map_err(lib_err)?;
        if predictor.task != policy.task() {
            return Err(bad(format!(
                "{}: the predictor is for {}, the policy for {}",
                folder.display(),
                predictor.task,
                policy.task()
            )));
        }
        let path = folder.join(SETTINGS_FILE);
        let mut settings = if path.is_file() {
            read_settings(&path).map_err(lib_err)?
        } else {
            Default::default()
        };
        settings.mode = MpcMode::Filter;
        let mut cfg = EnvConfig::new(policy.task());
        cfg.max_episode_steps = Some(max_steps);
        let env = MultiAgentEnv::new(&cfg).map_err(lib_err)?;
        let filter = SafetyFilter::new(
            &env,
            Some(Box::new(LearnedDynamics::new(predictor))),
            settings,
            cost_limit,
        )
        .map_err(lib_err)?;
        Ok(Self {
            filter: Mutex::new(filter),
            n_agents: env.n_agents(),
            state_dim: env.state_dim(),
            policy: Mutex::new(policy),
        })
    }

    /// The task of the folder's policy and predictor.
    #[getter]
    fn task(&self) -> PyResult<String> {
        Ok(locked(&self.policy)?.task().to_string())
    }

    /// A new episode: the full budget again, the warm start forgotten.
    fn reset(&self) -> PyResult<()> {
        locked(&self.filter)?.reset();
        Ok(())
    }

    /// The cost budget left this episode.
    #[getter]
    fn budget_left(&self) -> PyResult<f64> {
        Ok(locked(&self.filter)?.budget_left())
    }

    /// The action to execute in the global `state` for the `proposed` joint action, and what
    /// the filter did (intervention, status, budget left, predicted violation, solve time).
    fn filter<'py>(
        &self,
        py: Python<'py>,
        state: Vec<f64>,
        proposed: Vec<f64>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyDict>)> {
        if state.len() != self.state_dim {
            return Err(bad(format!(
                "state has {} entries; this task's global state has {}",
                state.len(),
                self.state_dim
            )));
        }
        finite("state", &state)?;
        finite("proposed action", &proposed)?;
        let policy = locked(&self.policy)?;
        let mut reference = StatePolicy::deterministic(policy.as_ref(), self.n_agents);
        // The policy reference is not Sync, so the GIL stays held for the ~1 ms solve.
        let out = locked(&self.filter)?
            .decide(&state, &proposed, Some(&mut reference))
            .map_err(lib_err)?;
        let d = PyDict::new(py);
        d.set_item("proposed", PyArray1::from_slice(py, &out.proposed))?;
        d.set_item("intervention", out.intervention)?;
        d.set_item("mpc_status", format!("{:?}", out.status))?;
        d.set_item("budget_left", out.budget_left)?;
        d.set_item("predicted_violation", out.predicted_violation)?;
        d.set_item("predicted_velocity", out.predicted_velocity)?;
        d.set_item("solve_ms", out.solve_ms)?;
        d.set_item("qp_ms", out.qp_ms)?;
        Ok((PyArray1::from_vec(py, out.applied), d))
    }

    /// Books the cost the executed step paid (the budget the next steps plan with).
    fn record_cost(&self, cost: f64) -> PyResult<()> {
        if !(cost.is_finite() && cost >= 0.0) {
            return Err(bad(format!("cost = {cost}: expected a finite number >= 0")));
        }
        locked(&self.filter)?.record_cost(cost);
        Ok(())
    }
}

/// The tasks' names: the paper's three, then the rest of the suite.
#[pyfunction]
fn tasks() -> Vec<String> {
    TaskId::ALL.iter().map(|t| t.to_string()).collect()
}

/// The files of each shipped shielded policy that loading it reads, embedded at build time so
/// that every wheel carries them, `pip install ./python` as well as `make python`.
macro_rules! shipped_policy {
    ($name:literal) => {
        (
            $name,
            &[
                (
                    "policy.safetensors",
                    include_bytes!(concat!(
                        "../../assets/policies/",
                        $name,
                        "/policy.safetensors"
                    )) as &[u8],
                ),
                (
                    "predictor.safetensors",
                    include_bytes!(concat!(
                        "../../assets/policies/",
                        $name,
                        "/predictor.safetensors"
                    )),
                ),
                (
                    "mpc_settings.json",
                    include_bytes!(concat!(
                        "../../assets/policies/",
                        $name,
                        "/mpc_settings.json"
                    )),
                ),
            ],
        )
    };
}

type PolicyFiles = (&'static str, &'static [(&'static str, &'static [u8])]);

const SHIPPED: [PolicyFiles; 3] = [
    shipped_policy!("halfcheetah-2x3-shielded"),
    shipped_policy!("ant-2x4-shielded"),
    shipped_policy!("swimmer-2x1-shielded"),
];

/// The names of the policies this build embeds.
#[pyfunction]
fn shipped_policies() -> Vec<&'static str> {
    SHIPPED.iter().map(|(name, _)| *name).collect()
}

/// A shipped policy's files as `(file name, bytes)`, for the package to write into a folder.
#[pyfunction]
fn shipped_policy_files<'py>(
    py: Python<'py>,
    name: &str,
) -> PyResult<Vec<(&'static str, Bound<'py, PyBytes>)>> {
    let Some((_, files)) = SHIPPED.iter().find(|(n, _)| *n == name) else {
        return Err(DeepSafeMpcError::new_err(format!(
            "no shipped policy {name:?}; this build has {:?}",
            shipped_policies()
        )));
    };
    Ok(files
        .iter()
        .map(|(file, bytes)| (*file, PyBytes::new(py, bytes)))
        .collect())
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("DeepSafeMpcError", m.py().get_type::<DeepSafeMpcError>())?;
    m.add_class::<Env>()?;
    m.add_class::<VectorEnv>()?;
    m.add_class::<Policy>()?;
    m.add_class::<Shield>()?;
    m.add_function(wrap_pyfunction!(load_policy_folder, m)?)?;
    m.add_function(wrap_pyfunction!(tasks, m)?)?;
    m.add_function(wrap_pyfunction!(shipped_policies, m)?)?;
    m.add_function(wrap_pyfunction!(shipped_policy_files, m)?)?;
    Ok(())
}
