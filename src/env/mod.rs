//! Environments: the Safety-Gymnasium multi-agent velocity tasks over any physics backend.

pub mod assets;
pub mod layout;
pub mod multi_agent;
pub mod obs;
pub mod spec;
pub mod tasks;
pub mod vec_env;

pub use assets::AssetSource;
pub use layout::{Coord, TaskLayout};
pub use multi_agent::{BackendKind, EnvConfig, MultiAgentEnv, Reset, Step, StepEnd, StepInfo};
pub use obs::ObsMode;
pub use spec::{Category, Robot, TaskId, TaskSpec, VelocityPoint};
pub use vec_env::VecEnv;
