//! The robot assets shipped with the crate, and where to load them from.
//!
//! By default the URDF + sidecar files under `assets/urdf/` are compiled into the library, so a
//! binary or an embedding program needs no files at run time. Setting an asset directory (or
//! `DEEPSAFEMPC_ASSETS`) loads them from disk instead, e.g. to try a modified model.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::error::Result;
use crate::physics::RobotModel;
use crate::physics::sidecar::Sidecar;

macro_rules! embedded {
    ($($stem:literal),*) => {
        /// (stem, URDF text, sidecar text) of every shipped robot.
        pub const EMBEDDED: &[(&str, &str, &str)] = &[$((
            $stem,
            include_str!(concat!("../../assets/urdf/", $stem, ".urdf")),
            include_str!(concat!("../../assets/urdf/", $stem, ".sim.json")),
        )),*];
    };
}
embedded!(
    "half_cheetah",
    "swimmer",
    "ant",
    "hopper",
    "walker2d",
    "humanoid"
);

/// Where robot models come from.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AssetSource {
    /// The copies compiled into the crate (or `DEEPSAFEMPC_ASSETS` when set).
    #[default]
    Embedded,
    /// `<dir>/<stem>.sim.json` and the URDF it names.
    Dir(PathBuf),
}

impl AssetSource {
    /// Loads the robot whose files are named `<stem>` (`half_cheetah`, `swimmer`, `ant`,
    /// `hopper`, `walker2d`, `humanoid`).
    pub fn load(&self, stem: &str) -> Result<Arc<RobotModel>> {
        match self {
            AssetSource::Dir(dir) => load_dir(dir, stem),
            AssetSource::Embedded => match std::env::var_os("DEEPSAFEMPC_ASSETS") {
                Some(dir) => load_dir(Path::new(&dir), stem),
                None => load_embedded(stem),
            },
        }
    }
}

fn load_dir(dir: &Path, stem: &str) -> Result<Arc<RobotModel>> {
    Ok(Arc::new(RobotModel::load_sidecar(
        dir.join(format!("{stem}.sim.json")),
    )?))
}

fn load_embedded(stem: &str) -> Result<Arc<RobotModel>> {
    let (_, urdf, side) = EMBEDDED
        .iter()
        .find(|(s, _, _)| *s == stem)
        .ok_or_else(|| crate::Error::Asset {
            path: PathBuf::from("assets/urdf"),
            element: stem.to_string(),
            message: "no such embedded robot".into(),
        })?;
    let side_path = PathBuf::from(format!("assets/urdf/{stem}.sim.json (embedded)"));
    let sidecar: Sidecar = serde_json::from_str(side).map_err(|e| crate::Error::Sidecar {
        path: side_path.clone(),
        message: e.to_string(),
    })?;
    let urdf_path = PathBuf::from(format!("assets/urdf/{} (embedded)", sidecar.urdf));
    Ok(Arc::new(RobotModel::from_parts(
        urdf, urdf_path, sidecar, side_path,
    )?))
}
