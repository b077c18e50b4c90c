//! The soft-constraint engine evaluates the multibody's kinematics itself (MuJoCo's order of
//! operations, `src/physics/rapier/tree.rs`): its link poses must be Rapier's own forward
//! kinematics of the same multibody, at any configuration. Its composite-rigid-body mass matrix
//! enters every acceleration compared with MuJoCo's in `tests/mujoco_contacts.rs` and
//! `tests/fidelity.rs`; here it must also be symmetric, positive on the diagonal and zero
//! between dofs of different branches (the pattern the tree-sparse factorisation relies on).

use deepsafempc::env::AssetSource;
use deepsafempc::physics::rapier::Contacts;
use deepsafempc::physics::{PhysicsBackend, RapierBackend, RapierSettings};

/// A deterministic stream of numbers in [-1, 1) (splitmix64).
struct Stream(u64);

impl Stream {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

fn backend(stem: &str, contacts: Contacts) -> RapierBackend {
    let model = AssetSource::Embedded.load(stem).unwrap();
    RapierBackend::new(model, &RapierSettings::default().with_contacts(contacts)).unwrap()
}

/// A configuration far from qpos0: every coordinate moved by up to ±3 (a free root's
/// quaternion drawn and normalised by the backend).
fn random_qpos(b: &RapierBackend, s: &mut Stream) -> Vec<f64> {
    let mut q: Vec<f64> = b.model().qpos0.clone();
    for x in q.iter_mut() {
        *x += 3.0 * s.next();
    }
    q
}

#[test]
fn tree_kinematics_are_rapiers_forward_kinematics() {
    let mut s = Stream(7);
    for stem in ["half_cheetah", "swimmer", "ant"] {
        let mut tree = backend(stem, Contacts::Mujoco);
        let mut rapier = backend(stem, Contacts::Rapier);
        let nv = tree.model().nv();
        let links = tree.model().links.len();
        for trial in 0..20 {
            let q = random_qpos(&tree, &mut s);
            tree.set_state(&q, &vec![0.0; nv]).unwrap();
            rapier.set_state(&q, &vec![0.0; nv]).unwrap();
            for l in 0..links {
                let (a, b) = (tree.link_pose(l), rapier.link_pose(l));
                for i in 0..3 {
                    assert!(
                        (a.pos[i] - b.pos[i]).abs() < 1e-12,
                        "{stem} trial {trial} link {l}: position {:?} vs Rapier {:?}",
                        a.pos,
                        b.pos
                    );
                }
                // q and −q are the same rotation.
                let d: f64 = (0..4).map(|i| a.quat[i] * b.quat[i]).sum();
                assert!(
                    (d.abs() - 1.0).abs() < 1e-12,
                    "{stem} trial {trial} link {l}: rotation {:?} vs Rapier {:?}",
                    a.quat,
                    b.quat
                );
            }
        }
    }
}

#[test]
fn mass_matrix_is_symmetric_positive_and_tree_sparse() {
    let mut s = Stream(11);
    for stem in ["half_cheetah", "swimmer", "ant", "humanoid"] {
        let mut b = backend(stem, Contacts::Mujoco);
        let model = b.model().clone();
        let nv = model.nv();
        // Dofs on one chain: the root's, plus the hinges from a link up to the root.
        let mut chain_of = vec![Vec::<usize>::new(); model.links.len()];
        for (l, link) in model.links.iter().enumerate() {
            let mut dofs: Vec<usize> = link.parent.map(|p| chain_of[p].clone()).unwrap_or_default();
            if link.parent.is_none() {
                dofs.extend(0..model.root_nv());
            }
            if let Some(j) = model.joints.iter().find(|j| j.link == l) {
                dofs.push(j.qvel_index);
            }
            chain_of[l] = dofs;
        }
        let related =
            |i: usize, j: usize| chain_of.iter().any(|c| c.contains(&i) && c.contains(&j));
        for _ in 0..10 {
            let q = random_qpos(&b, &mut s);
            b.set_state(&q, &vec![0.0; nv]).unwrap();
            let snap = b.constraint_snapshot(&vec![0.0; model.nu()]).unwrap();
            let mass = &snap.mass;
            for i in 0..nv {
                assert!(
                    mass[i * nv + i] > 0.0,
                    "{stem}: M[{i}][{i}] = {}",
                    mass[i * nv + i]
                );
                for j in 0..nv {
                    assert_eq!(
                        mass[i * nv + j],
                        mass[j * nv + i],
                        "{stem}: M not symmetric"
                    );
                    if !related(i, j) {
                        assert_eq!(
                            mass[i * nv + j],
                            0.0,
                            "{stem}: M[{i}][{j}] couples two branches"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn self_collision_pairs_follow_mujocos_filters() {
    let pairs = |stem: &str| -> Vec<(String, String, usize)> {
        let model = deepsafempc::env::AssetSource::Embedded.load(stem).unwrap();
        deepsafempc::physics::constraint::ConstraintModel::new(&model)
            .unwrap()
            .pairs
            .iter()
            .map(|p| {
                let [a, b] = &p.geoms;
                (a.name.clone(), b.name.clone(), p.pair.condim)
            })
            .collect()
    };
    // The Hopper's geoms collide with each other (conaffinity 1); parent-child pairs
    // (torso-thigh, thigh-leg, leg-foot) are filtered, the rest remain, frictionless.
    let hopper: Vec<_> = [
        ("torso_geom", "leg_geom"),
        ("torso_geom", "foot_geom"),
        ("thigh_geom", "foot_geom"),
    ]
    .iter()
    .map(|(a, b)| (a.to_string(), b.to_string(), 1))
    .collect();
    assert_eq!(pairs("hopper"), hopper);
    // The Humanoid's geoms all collide (contype = conaffinity = 1): 109 pairs survive MuJoCo
    // 3.17's filters (counted by its own `body_weldid` / `body_parentid` tests on the compiled
    // model), all frictionless. Its waist, hips and shoulders are chains of joint frames whose
    // filters must see one body: the torso does not meet the lower waist (its child through
    // the abdomen frames) nor the upper arms, the pelvis not the thighs; the foot, welded to
    // the shin, meets neither the shin nor the thigh (the weld body's parent).
    let humanoid = pairs("humanoid");
    assert_eq!(humanoid.len(), 109);
    assert!(humanoid.iter().all(|p| p.2 == 1));
    let has = |a: &str, b: &str| {
        humanoid
            .iter()
            .any(|p| (p.0 == a && p.1 == b) || (p.0 == b && p.1 == a))
    };
    for (a, b) in [
        ("torso1", "butt"),
        ("lwaist", "right_uarm1"),
        ("right_foot", "left_foot"),
        ("right_hand", "left_hand"),
        ("butt", "right_shin1"),
    ] {
        assert!(has(a, b), "{a}–{b} collides in MuJoCo");
    }
    for (a, b) in [
        ("torso1", "lwaist"),
        ("uwaist", "lwaist"),
        ("lwaist", "butt"),
        ("butt", "right_thigh1"),
        ("torso1", "right_uarm1"),
        ("right_uarm1", "right_larm"),
        ("right_foot", "right_shin1"),
        ("right_foot", "right_thigh1"),
    ] {
        assert!(!has(a, b), "{a}–{b} is filtered in MuJoCo");
    }
    // Robot geoms of conaffinity 0 never meet each other.
    for stem in ["half_cheetah", "swimmer", "ant", "walker2d"] {
        assert!(pairs(stem).is_empty(), "{stem}");
    }
}

/// MuJoCo's body quantities on Rapier (checked against MuJoCo itself in
/// `tests/mujoco_backend.rs`): the first moments about the robot's COM sum to zero, the masses
/// are the model's, the world row is empty, and a reset leaves no contact force until a step.
#[test]
fn humanoid_body_quantities_are_consistent() {
    let mut b = backend("humanoid", Contacts::Mujoco);
    let model = b.model().clone();
    let r = deepsafempc::validate::reference::ReferenceRun::load(
        deepsafempc::validate::refdata::default_refdata_dir()
            .join("mujoco_3_17/humanoid_random.json"),
    )
    .unwrap();
    b.set_state(&r.steps.qpos[59], &r.steps.qvel[59]).unwrap();
    let at_reset = b.body_quantities().unwrap();
    assert!(at_reset.cfrc_ext.iter().flatten().all(|&x| x == 0.0));
    b.step(&r.actions[60]).unwrap();
    let q = b.body_quantities().unwrap();
    let masses: Vec<f64> = model.bodies().map(|l| model.links[l].mass).collect();
    assert_eq!(&q.mass[1..], &masses[..]);
    assert_eq!(
        (q.cinert[0], q.cvel[0], q.cfrc_ext[0]),
        ([0.0; 10], [0.0; 6], [0.0; 6])
    );
    for k in 6..9 {
        let moment: f64 = q.cinert.iter().map(|c| c[k]).sum();
        assert!(moment.abs() < 1e-12, "first moment {k}: {moment}");
    }
    assert!(
        q.cfrc_ext.iter().any(|f| f[5] > 1.0),
        "lying on the floor, something pushes up"
    );
    assert!(q.qfrc_actuator.iter().any(|&f| f != 0.0));
}
