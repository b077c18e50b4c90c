//! MJCF export from the URDF + sidecar assets (checked against real MuJoCo by
//! `tools/check_mjcf.py`; here: structure and exact number round trips).

mod common;

use deepsafempc::env::TaskId;
use deepsafempc::physics::mjcf::to_mjcf;

#[test]
fn mjcf_has_every_body_joint_geom_and_actuator() {
    for task in TaskId::ALL {
        let env = common::env(task);
        let m = env.model();
        let xml = to_mjcf(m);
        assert_eq!(
            xml.matches("<body ").count(),
            m.bodies().count(),
            "{task} bodies"
        );
        let root_joints = if m.root_nq() == 7 { 0 } else { 3 };
        assert_eq!(
            xml.matches("<joint ").count(),
            m.joints.len() + root_joints,
            "{task} joints"
        );
        assert_eq!(
            xml.matches("<freejoint ").count(),
            usize::from(m.root_nq() == 7),
            "{task} free joint"
        );
        let geoms: usize = m.links.iter().map(|l| l.geoms.len()).sum();
        assert_eq!(
            xml.matches("<geom ").count(),
            geoms + 1,
            "{task} geoms + floor"
        );
        assert_eq!(xml.matches("<motor ").count(), m.nu(), "{task} motors");
        // Masses are written so that they parse back to the same f64 (a body of several
        // hinges is one MuJoCo body: its massless joint frames are folded into it).
        for l in m.bodies().map(|b| &m.links[b]) {
            let needle = format!("mass=\"{:?}\"", l.mass);
            assert!(xml.contains(&needle), "{task}: {needle}");
        }
        assert!(xml.contains(
            if m.options.integrator == deepsafempc::physics::sidecar::Integrator::Rk4 {
                "RK4"
            } else {
                "Euler"
            }
        ));
    }
}
