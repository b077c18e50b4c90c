//! MuJoCo's constraint model on Rapier, piece by piece, against one full contact state per
//! model recorded from mujoco 3.17.0 (`tests/data/mujoco_vectors_3.17.0.txt`, from
//! `tools/mujoco-contacts-verify/vectors.py`): inverse weights, contact geometry and frames,
//! impedance, K/B, R, aref, the solved forces and accelerations, and the optimality conditions.
#![allow(clippy::needless_range_loop)]

use std::collections::HashMap;

use deepsafempc::env::AssetSource;
use deepsafempc::physics::constraint::rows::RowKind;
use deepsafempc::physics::rapier::{ConstraintSnapshot, Contacts};
use deepsafempc::physics::{PhysicsBackend, RapierBackend, RapierSettings};

/// One model's block of the vectors file: named number lists.
struct Vectors {
    fields: HashMap<String, Vec<f64>>,
    body_tran: Vec<(String, f64)>,
    contacts: Vec<HashMap<String, Vec<f64>>>,
}

fn numbers(s: &str) -> Vec<f64> {
    s.replace(['[', ']', ','], " ")
        .split_whitespace()
        .filter_map(|t| t.parse().ok())
        .collect()
}

fn vectors(model: &str) -> Vectors {
    let text = include_str!("data/mujoco_vectors_3.17.0.txt");
    let block = text
        .split("===== ")
        .find(|b| b.starts_with(model))
        .unwrap_or_else(|| panic!("no block for {model}"));
    let mut v = Vectors {
        fields: HashMap::new(),
        body_tran: Vec::new(),
        contacts: Vec::new(),
    };
    let mut in_bodies = false;
    for line in block.lines().skip(1) {
        let t = line.trim();
        if t.starts_with("body_invweight0") {
            in_bodies = true;
            continue;
        }
        if in_bodies {
            let parts: Vec<&str> = t.splitn(3, ' ').collect();
            if parts.len() == 3 && parts[0].parse::<usize>().is_ok() {
                v.body_tran
                    .push((parts[1].to_string(), numbers(parts[2])[0]));
                continue;
            }
            in_bodies = false;
        }
        if let Some(rest) = t.strip_prefix("contact ") {
            let mut c = HashMap::new();
            for key in ["dist", "pos", "includemargin"] {
                let after = rest.split(&format!("{key} ")).nth(1).unwrap();
                let val = if key == "pos" {
                    after.split(']').next().unwrap().to_string()
                } else {
                    after.split_whitespace().next().unwrap().to_string()
                };
                c.insert(key.to_string(), numbers(&val));
            }
            v.contacts.push(c);
        } else if let Some(rest) = t.strip_prefix("frame ") {
            let frame = rest.split(']').next().unwrap();
            v.contacts
                .last_mut()
                .unwrap()
                .insert("frame".into(), numbers(frame));
        } else if let Some((key, rest)) = t.split_once([' ', ':'])
            && (key.starts_with("dof_invweight0")
                || key.starts_with("efc_")
                || ["qpos", "qvel", "ctrl", "qacc", "qfrc_constraint"].contains(&key))
        {
            v.fields
                .insert(key.trim_end_matches(':').to_string(), numbers(rest));
        }
    }
    v
}

fn backend(stem: &str) -> RapierBackend {
    let model = AssetSource::Embedded.load(stem).unwrap();
    let settings = RapierSettings::default().with_contacts(Contacts::Mujoco);
    RapierBackend::new(model, &settings).unwrap()
}

fn close(a: f64, b: f64, rel: f64, what: &str) {
    assert!(
        (a - b).abs() <= rel * b.abs().max(1.0),
        "{what}: ours {a}, mujoco {b}"
    );
}

fn snapshot(stem: &str, v: &Vectors) -> (RapierBackend, ConstraintSnapshot) {
    let mut b = backend(stem);
    b.set_state(&v.fields["qpos"], &v.fields["qvel"]).unwrap();
    let snap = b
        .constraint_snapshot(&v.fields["ctrl"])
        .expect("forward pass");
    (b, snap)
}

fn check_model(stem: &str, name: &str) {
    let v = vectors(name);
    let (b, snap) = snapshot(stem, &v);
    // Inverse weights at qpos0 (MuJoCo's body_invweight0 / dof_invweight0).
    for (ours, theirs) in snap.dof_invweight.iter().zip(&v.fields["dof_invweight0"]) {
        close(*ours, *theirs, 1e-12, "dof_invweight0");
    }
    assert_eq!(snap.dof_invweight.len(), v.fields["dof_invweight0"].len());
    // MuJoCo's bodies after the world are our links, in order.
    for (l, (body, tran)) in v.body_tran.iter().skip(1).enumerate() {
        close(
            snap.link_tran_invweight[l],
            *tran,
            1e-12,
            &format!("body_invweight0 of {body}"),
        );
    }
    // Contacts: count, distance, position, frame (exact up to rounding).
    let active: Vec<_> = snap.rows.contacts.iter().filter(|c| c.active).collect();
    assert_eq!(snap.rows.contacts.len(), v.contacts.len(), "contact count");
    for (ours, theirs) in snap.rows.contacts.iter().zip(&v.contacts) {
        close(ours.geometry.dist, theirs["dist"][0], 1e-12, "contact dist");
        for k in 0..3 {
            close(ours.geometry.pos[k], theirs["pos"][k], 1e-12, "contact pos");
        }
        for (r, axis) in ours.geometry.frame.iter().enumerate() {
            for k in 0..3 {
                close(axis[k], theirs["frame"][3 * r + k], 1e-12, "contact frame");
            }
        }
        let margin = b
            .constraint_model()
            .unwrap()
            .contact_params(ours.source)
            .pair
            .margin;
        close(margin, theirs["includemargin"][0], 1e-15, "includemargin");
    }
    assert!(!active.is_empty());
    // Rows: types in MuJoCo's order (limits 3 before contact edges 6), pos, KBIP, R, aref.
    let types: Vec<f64> = snap
        .rows
        .kind
        .iter()
        .map(|k| match k {
            RowKind::Limit { .. } => 3.0,
            RowKind::Contact { .. } => 6.0,
        })
        .collect();
    assert_eq!(types, v.fields["efc_type"], "row types");
    let kbip = &v.fields["efc_KBIP"];
    let model = b.constraint_model().unwrap();
    for i in 0..snap.rows.len() {
        close(snap.rows.pos[i], v.fields["efc_pos"][i], 1e-12, "efc_pos");
        let params = match snap.rows.kind[i] {
            RowKind::Limit { limit, .. } => model.limits[limit].params,
            RowKind::Contact { contact, .. } => {
                model
                    .contact_params(snap.rows.contacts[contact].source)
                    .pair
                    .params
            }
        };
        let (k, bb) = params.stiffness_damping();
        close(k, kbip[4 * i], 1e-12, "K");
        close(bb, kbip[4 * i + 1], 1e-12, "B");
        close(snap.rows.impedance[i], kbip[4 * i + 2], 1e-12, "impedance");
        close(snap.rows.r[i], v.fields["efc_R"][i], 1e-10, "R");
        close(snap.rows.aref[i], v.fields["efc_aref"][i], 1e-9, "aref");
    }
    // Solution: MuJoCo stops at its tolerance from its own warm start; ours starts from zero.
    for (i, (ours, theirs)) in snap.force.iter().zip(&v.fields["efc_force"]).enumerate() {
        close(*ours, *theirs, 1e-5, &format!("efc_force[{i}]"));
    }
    for (ours, theirs) in snap.qacc.iter().zip(&v.fields["qacc"]) {
        close(*ours, *theirs, 1e-5, "qacc");
    }
    for (ours, theirs) in snap
        .qfrc_constraint
        .iter()
        .zip(&v.fields["qfrc_constraint"])
    {
        close(*ours, *theirs, 1e-5, "qfrc_constraint");
    }
    optimality(&snap);
}

/// KKT conditions of the primal problem: `M (a − a_s) = Jᵀ f`, `f = D·max(0, aref − J a) ≥ 0`.
fn optimality(s: &ConstraintSnapshot) {
    let nv = s.qacc.len();
    let scale: f64 = (0..nv).map(|k| s.mass[k * nv + k]).sum();
    for r in 0..nv {
        let lhs: f64 = (0..nv)
            .map(|c| s.mass[r * nv + c] * (s.qacc[c] - s.qacc_smooth[c]))
            .sum();
        assert!(
            (lhs - s.qfrc_constraint[r]).abs() < 1e-6 * scale.max(1.0) * (1.0 + lhs.abs()),
            "stationarity row {r}: {lhs} vs {}",
            s.qfrc_constraint[r]
        );
    }
    for i in 0..s.rows.len() {
        let ja: f64 = (0..nv).map(|c| s.rows.jac[i * nv + c] * s.qacc[c]).sum();
        let f = s.rows.d[i] * (s.rows.aref[i] - ja).max(0.0);
        assert!(s.force[i] >= 0.0);
        assert!(
            (f - s.force[i]).abs() <= 1e-9 * (1.0 + f.abs()),
            "row {i} force {} vs {f}",
            s.force[i]
        );
    }
}

#[test]
fn halfcheetah_contact_state_matches_mujoco() {
    check_model("half_cheetah", "halfcheetah");
}

#[test]
fn ant_contact_state_matches_mujoco() {
    check_model("ant", "ant");
}

#[test]
fn rapier_contacts_remain_available() {
    let model = AssetSource::Embedded.load("half_cheetah").unwrap();
    let settings = RapierSettings::default().with_contacts(Contacts::Rapier);
    let mut b = RapierBackend::new(model, &settings).unwrap();
    assert_eq!(b.contacts(), Contacts::Rapier);
    assert!(b.constraint_snapshot(&[0.0; 6]).is_none());
    b.step(&[0.5; 6]).unwrap();
    let mut q = vec![0.0; 9];
    let mut v = vec![0.0; 9];
    b.get_state(&mut q, &mut v);
    assert!(q.iter().chain(&v).all(|x| x.is_finite()));
}
