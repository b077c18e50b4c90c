//! Building a Rapier world from a [`RobotModel`].

use std::sync::Arc;

use rapier3d_f64::prelude::*;

use super::{FluidLink, HingeDof, RapierBackend, RapierSettings, to_pose, to_rot, to_vec};
use crate::error::{Error, Result};
use crate::physics::fluid::InertiaBox;
use crate::physics::math::{self as m};
use crate::physics::model::{RobotModel, RootKind, Shape};
use crate::physics::sidecar::{RapierIntegrator, RapierLimits};

fn unsupported(
    model: &RobotModel,
    element: impl Into<String>,
    message: impl Into<String>,
) -> Error {
    Error::Asset {
        path: model.sidecar_path.clone(),
        element: element.into(),
        message: message.into(),
    }
}

/// Index (0, 1, 2) and sign of a coordinate axis, if `axis` is one.
fn coordinate_axis(axis: m::Vec3) -> Option<(usize, f64)> {
    let k = (0..3).max_by(|&a, &b| axis[a].abs().total_cmp(&axis[b].abs()))?;
    let off: f64 = (0..3).filter(|&i| i != k).map(|i| axis[i].abs()).sum();
    (off < 1e-12 && (axis[k].abs() - 1.0).abs() < 1e-12).then(|| (k, axis[k].signum()))
}

/// MuJoCo's collision rule on contype/conaffinity.
fn can_collide(ct1: u32, ca1: u32, ct2: u32, ca2: u32) -> bool {
    (ct1 & ca2) != 0 || (ct2 & ca1) != 0
}

/// A root coordinate's Rapier axis (0–5), its rank among the root's free DoFs, and its sign.
type RootAxis = (usize, usize, f64);

/// Links fused into bodies: for each link, its body and its pose in that body (links fixed to
/// their parent join the parent's body); for each body, its links.
struct Fusion {
    link_body: Vec<(usize, Pose)>,
    body_links: Vec<Vec<usize>>,
}

/// How the multibody's DoFs map onto the model's: the root link, each body's multibody link,
/// the root coordinates' velocity indices and each hinge's.
struct DofMaps {
    root_link_id: MultibodyLinkId,
    body_mb_link: Vec<usize>,
    root_map: Vec<(usize, usize, f64)>,
    root_dof_offset: usize,
    hinge_vel: Vec<usize>,
}

/// A Rapier world for `model`: bodies, the root and hinge joints of one multibody, colliders
/// and fluid sources, in that order (steps 1–7 below).
pub(super) fn build(
    model: Arc<RobotModel>,
    substeps: usize,
    integrator: RapierIntegrator,
    settings: &RapierSettings,
) -> Result<RapierBackend> {
    let mdl = &*model;
    let mut world = new_world(mdl, substeps, settings);
    let fusion = fuse_fixed_links(mdl);
    let bodies = insert_bodies(&mut world, mdl, &fusion);
    let ground = world.insert_body(RigidBodyBuilder::fixed().build());
    let (root_joint, root_map_axes) = root_joint(mdl)?;
    world
        .insert_multibody_joint(ground, bodies[0], root_joint)
        .ok_or_else(|| unsupported(mdl, "root", "Rapier refused the root joint"))?;
    let mut hinges = insert_hinges(&mut world, mdl, &fusion, &bodies, integrator, settings)?;
    let dofs = configure_dofs(&mut world, mdl, &bodies, &root_map_axes, &mut hinges)?;
    let any_contact = insert_colliders(&mut world, mdl, &fusion, &bodies);
    let fluid = fluid_links(mdl, &fusion);
    if integrator == RapierIntegrator::Rk4 && (any_contact || mdl.root.kind == RootKind::Free) {
        return Err(unsupported(
            mdl,
            "rapier.integrator",
            "rk4 needs a contact-free robot with a planar root; use euler (with substeps) instead",
        ));
    }
    // Inverse weights are measured at qpos0 once the world exists (`RapierBackend::new`).
    let soft_limits = if integrator == RapierIntegrator::Rk4
        || settings.limits.unwrap_or(mdl.rapier.limits) == RapierLimits::Soft
    {
        super::rk4::soft_limits(mdl)
    } else {
        Vec::new()
    };

    // Rapier finalises inserted bodies' mass properties only inside its first step; do it now,
    // so that a freshly built world (after `set_state`) steps exactly like a running one.
    for &b in &bodies {
        let colliders = &world.colliders;
        world.bodies[b].recompute_mass_properties_from_colliders(colliders);
    }

    let actuators = mdl
        .actuators
        .iter()
        .map(|a| (a.joint, a.gear, a.ctrlrange))
        .collect();
    let n_hinges = hinges.len();
    Ok(RapierBackend {
        model: model.clone(),
        substeps,
        world,
        bodies,
        link_body: fusion.link_body,
        root_mb_link: dofs.root_link_id.id,
        body_mb_link: dofs.body_mb_link,
        root_map: dofs.root_map,
        root_dof_offset: dofs.root_dof_offset,
        hinges,
        hinge_vel: dofs.hinge_vel,
        actuators,
        fluid,
        hinge_torque: vec![0.0; n_hinges],
        scratch_angles: Vec::with_capacity(n_hinges),
        scratch_limit: Vec::with_capacity(n_hinges),
        scratch_twists: Vec::new(),
        integrator,
        settings: settings.clone(),
        soft_limits,
        soft: None,
    })
}

/// An empty world with the model's gravity and step, and the solver knobs of `settings`.
fn new_world(mdl: &RobotModel, substeps: usize, settings: &RapierSettings) -> PhysicsWorld {
    let mut world = PhysicsWorld::new();
    world.gravity = to_vec(mdl.options.gravity);
    world.integration_parameters.dt = mdl.options.timestep / substeps as f64;
    // One solver substep per Rapier step: matches MuJoCo's one-constraint-solve-per-timestep
    // discretisation best (rapier-spike.md §3); finer time resolution comes from `substeps`.
    world.integration_parameters.num_solver_iterations = 1;
    world.integration_parameters.max_ccd_substeps = 0;
    // No impulse warm start: the next state is then a function of (qpos, qvel, ctrl) alone, as in
    // MuJoCo (whose solver converges to tolerance), so restoring a state restores the future.
    world.integration_parameters.warmstart_coefficient = 0.0;
    let ip = &mut world.integration_parameters;
    if let Some(n) = settings.pgs_iterations {
        ip.num_internal_pgs_iterations = n;
    }
    if let Some(n) = settings.stabilization_iterations {
        ip.num_internal_stabilization_iterations = n;
    }
    if let Some(e) = settings.allowed_linear_error {
        ip.normalized_allowed_linear_error = e;
    }
    if let Some(v) = settings.max_corrective_velocity {
        ip.normalized_max_corrective_velocity = v;
    }
    if let Some((frequency, damping)) = settings.contact_softness {
        ip.static_contact_softness = SpringCoefficients::new(frequency, damping);
    }
    world
}

/// Step 1: Fuses links that are fixed to their parent into one body each.
fn fuse_fixed_links(mdl: &RobotModel) -> Fusion {
    let mut link_body: Vec<(usize, Pose)> = Vec::with_capacity(mdl.links.len());
    let mut body_links: Vec<Vec<usize>> = Vec::new();
    for (i, link) in mdl.links.iter().enumerate() {
        if i == 0 || link.joint.is_some() {
            link_body.push((body_links.len(), Pose::IDENTITY));
            body_links.push(vec![i]);
        } else {
            let p = link.parent.expect("non-root links have a parent");
            let (b, in_b) = link_body[p];
            link_body.push((b, in_b * to_pose(&link.origin)));
            body_links[b].push(i);
        }
    }
    Fusion {
        link_body,
        body_links,
    }
}

/// Step 2: Bodies with the summed mass properties of their links (colliders have zero density), at
/// their world pose for qpos = 0.
fn insert_bodies(
    world: &mut PhysicsWorld,
    mdl: &RobotModel,
    fusion: &Fusion,
) -> Vec<RigidBodyHandle> {
    let (link_body, body_links) = (&fusion.link_body, &fusion.body_links);
    // World pose of every body at qpos = 0 (the multibody will overwrite them, but starting
    // consistent avoids a spurious first-step correction).
    let mut link_world: Vec<m::Pose> = Vec::with_capacity(mdl.links.len());
    for link in &mdl.links {
        let w = match link.parent {
            None => match mdl.root.kind {
                RootKind::Planar { .. } => mdl.root.origin,
                RootKind::Free => m::Pose::IDENTITY,
            },
            Some(p) => link_world[p].compose(&link.origin),
        };
        link_world.push(w);
    }

    let mut bodies = Vec::with_capacity(body_links.len());
    for links in body_links {
        let mut mprops = MassProperties::default();
        for &l in links {
            let link = &mdl.links[l];
            let in_body = link_body[l].1;
            mprops += MassProperties::with_principal_inertia_frame(
                in_body.transform_point(to_vec(link.com)),
                link.mass,
                to_vec(link.principal_inertia),
                in_body.rotation * to_rot(link.inertia_frame),
            );
        }
        let pose = to_pose(&link_world[links[0]]);
        let rb = RigidBodyBuilder::dynamic()
            .pose(pose)
            .additional_mass_properties(mprops)
            .linear_damping(0.0)
            .angular_damping(0.0)
            .can_sleep(false)
            .build();
        bodies.push(world.insert_body(rb));
    }
    bodies
}

/// Step 3: The root joint to the world, and for each root coordinate (Rapier axis, rank among the
/// free DoFs, sign).
fn root_joint(mdl: &RobotModel) -> Result<(GenericJoint, Vec<RootAxis>)> {
    Ok(match mdl.root.kind {
        RootKind::Planar { normal } => {
            let (n, _) = coordinate_axis(normal).ok_or_else(|| {
                unsupported(
                    mdl,
                    "root",
                    "the Rapier backend needs the planar normal along a coordinate axis",
                )
            })?;
            let lin = [
                JointAxesMask::LIN_X,
                JointAxesMask::LIN_Y,
                JointAxesMask::LIN_Z,
            ];
            let ang = [
                JointAxesMask::ANG_X,
                JointAxesMask::ANG_Y,
                JointAxesMask::ANG_Z,
            ];
            let mut locked = lin[n];
            for (k, a) in ang.iter().enumerate() {
                if k != n {
                    locked |= *a;
                }
            }
            // Rapier's generic joint translates along the root frame's axes before it rotates,
            // which is MuJoCo's joint loop only when the slides come first (as in every -v4
            // model); refuse the other order rather than simulate two different robots.
            let dofs = &mdl.root.dofs;
            if let Some(i) = (1..dofs.len()).find(|&i| dofs[i].is_slide && !dofs[i - 1].is_slide) {
                return Err(unsupported(
                    mdl,
                    format!("root.dofs[{i}] ('{}')", dofs[i].name),
                    "the planar root's slides must come before its hinge",
                ));
            }
            // Rapier orders free DoFs: linear axes ascending, then the angular one.
            let free_lin: Vec<usize> = (0..3).filter(|&k| k != n).collect();
            let mut map = Vec::new();
            for (i, d) in mdl.root.dofs.iter().enumerate() {
                let el = format!("root.dofs[{i}] ('{}')", d.name);
                let (k, sign) = coordinate_axis(d.axis).ok_or_else(|| {
                    unsupported(
                        mdl,
                        &el,
                        "the Rapier backend needs root axes along coordinate axes",
                    )
                })?;
                if d.stiffness != 0.0 {
                    return Err(unsupported(
                        mdl,
                        &el,
                        "root springs are not supported by the Rapier backend",
                    ));
                }
                if d.is_slide {
                    let rank = free_lin.iter().position(|&f| f == k).ok_or_else(|| {
                        unsupported(mdl, &el, "a planar root's slide must lie in its plane")
                    })?;
                    map.push((k, rank, sign));
                } else {
                    map.push((3 + k, 2, sign));
                }
            }
            let joint = GenericJointBuilder::new(locked)
                .local_frame1(to_pose(&mdl.root.origin))
                .local_frame2(Pose::IDENTITY)
                .contacts_enabled(false)
                .build();
            (joint, map)
        }
        RootKind::Free => {
            let joint = GenericJointBuilder::new(JointAxesMask::empty())
                .local_frame1(Pose::IDENTITY)
                .local_frame2(Pose::IDENTITY)
                .contacts_enabled(false)
                .build();
            (joint, Vec::new())
        }
    })
}

/// Step 4: One revolute multibody joint per hinge.
fn insert_hinges(
    world: &mut PhysicsWorld,
    mdl: &RobotModel,
    fusion: &Fusion,
    bodies: &[RigidBodyHandle],
    integrator: RapierIntegrator,
    settings: &RapierSettings,
) -> Result<Vec<HingeDof>> {
    let link_body = &fusion.link_body;
    let mut hinges = Vec::with_capacity(mdl.joints.len());
    for hinge in &mdl.joints {
        let link = &mdl.links[hinge.link];
        let parent_link = link.parent.expect("hinged links have a parent");
        let (child_body, _) = link_body[hinge.link];
        let (parent_body, parent_in_body) = link_body[parent_link];
        // Joint frames whose x axis is the hinge axis; at zero angle the child sits at `origin`.
        let q = Rotation::from_rotation_arc(Vector::X, to_vec(hinge.axis));
        let frame1 = parent_in_body * to_pose(&link.origin) * Pose::from_rotation(q);
        let frame2 = Pose::from_rotation(q);
        let mut builder = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
            .local_frame1(frame1)
            .local_frame2(frame2)
            .contacts_enabled(false);
        // Under RK4 the limits are MuJoCo-style soft constraints evaluated by `rk4.rs`.
        let soft = integrator == RapierIntegrator::Rk4
            || settings.limits.unwrap_or(mdl.rapier.limits) == RapierLimits::Soft;
        if let (Some(limit), false) = (hinge.limit, soft) {
            builder = builder.limits(JointAxis::AngX, limit);
        }
        world
            .insert_multibody_joint(bodies[parent_body], bodies[child_body], builder.build())
            .ok_or_else(|| {
                unsupported(
                    mdl,
                    format!("joint '{}'", hinge.name),
                    "Rapier refused the joint",
                )
            })?;
        hinges.push(HingeDof {
            mb_link: 0,
            child: child_body,
            parent: parent_body,
            axis_in_child: to_vec(hinge.axis),
            stiffness: hinge.stiffness,
            springref: hinge.springref,
        });
    }
    Ok(hinges)
}

/// Step 5: Per-DoF damping, armature and friction on the multibody (overwriting Rapier's default 0.1
/// angular damping), and the DoF index maps; sets each hinge's multibody link.
fn configure_dofs(
    world: &mut PhysicsWorld,
    mdl: &RobotModel,
    bodies: &[RigidBodyHandle],
    root_map_axes: &[RootAxis],
    hinges: &mut [HingeDof],
) -> Result<DofMaps> {
    let root_link_id = *world
        .multibody_joints
        .rigid_body_link(bodies[0])
        .expect("root body in multibody");
    let body_mb_link: Vec<usize> = bodies
        .iter()
        .map(|&b| {
            world
                .multibody_joints
                .rigid_body_link(b)
                .expect("body in multibody")
                .id
        })
        .collect();
    let mb = world
        .multibody_joints
        .get_multibody_mut(root_link_id.multibody)
        .expect("multibody");
    // Rapier decides whether the multibody root is fixed at the first forward kinematics.
    mb.forward_kinematics(&world.bodies, true);
    if mb.num_links() != bodies.len() + 1 {
        return Err(unsupported(
            mdl,
            "root",
            "the robot did not assemble into one multibody",
        ));
    }
    let root_dof_offset = mb.link(root_link_id.id).expect("root link").assembly_id();
    let ndofs = mb.ndofs();
    if ndofs != mdl.nv() {
        return Err(unsupported(
            mdl,
            "root",
            format!("multibody has {ndofs} DoFs, model has nv = {}", mdl.nv()),
        ));
    }
    let mut damping = vec![0.0; ndofs];
    let mut armature = vec![0.0; ndofs];
    let mut friction = vec![0.0; ndofs];
    let root_map: Vec<(usize, usize, f64)> = root_map_axes
        .iter()
        .map(|&(coord, rank, sign)| (coord, root_dof_offset + rank, sign))
        .collect();
    for (d, &(_, vidx, _)) in mdl.root.dofs.iter().zip(root_map.iter()) {
        damping[vidx] = d.damping;
        armature[vidx] = d.armature;
    }
    let mut hinge_vel = Vec::with_capacity(hinges.len());
    for (h, hinge) in mdl.joints.iter().enumerate() {
        let lid = body_mb_link[hinges[h].child];
        hinges[h].mb_link = lid;
        let vidx = mb.link(lid).expect("hinge link").assembly_id();
        damping[vidx] = hinge.damping;
        armature[vidx] = hinge.armature;
        friction[vidx] = hinge.frictionloss;
        hinge_vel.push(vidx);
    }
    mb.damping_mut().copy_from_slice(&damping);
    mb.armature_mut().copy_from_slice(&armature);
    mb.frictions_mut().copy_from_slice(&friction);
    mb.set_self_contacts_enabled(false);
    Ok(DofMaps {
        root_link_id,
        body_mb_link,
        root_map,
        root_dof_offset,
        hinge_vel,
    })
}

/// Step 6: Colliders that can touch the floor, and the floor itself; whether there are any.
fn insert_colliders(
    world: &mut PhysicsWorld,
    mdl: &RobotModel,
    fusion: &Fusion,
    bodies: &[RigidBodyHandle],
) -> bool {
    let link_body = &fusion.link_body;
    let floor = &mdl.floor;
    let mut any_contact = false;
    for (l, link) in mdl.links.iter().enumerate() {
        let (b, in_body) = link_body[l];
        for g in &link.geoms {
            let c = &g.contact;
            if !can_collide(c.contype, c.conaffinity, floor.contype, floor.conaffinity) {
                continue;
            }
            any_contact = true;
            let inflate = c.margin - c.gap;
            let shape = match g.shape {
                Shape::Capsule {
                    radius,
                    half_length,
                } => ColliderBuilder::capsule_z(half_length, radius + inflate),
                Shape::Sphere { radius } => ColliderBuilder::ball(radius + inflate),
            };
            let col = shape
                .position(in_body * to_pose(&g.pose))
                .density(0.0)
                .friction(c.friction[0])
                .friction_combine_rule(CoefficientCombineRule::Max)
                .restitution(0.0)
                .collision_groups(InteractionGroups::new(
                    Group::from_bits_truncate(c.contype),
                    Group::from_bits_truncate(c.conaffinity),
                    InteractionTestMode::Or,
                ))
                .build();
            world.insert_collider(col, Some(bodies[b]));
        }
    }
    if any_contact {
        let normal = to_vec(m::quat_z_axis(floor.quat));
        let lift = floor.margin - floor.gap;
        let col = ColliderBuilder::halfspace(rapier3d_f64::na::Unit::new_unchecked(Vector::Z))
            .position(Pose::from_parts(
                to_vec(floor.pos) + normal * lift,
                to_rot(floor.quat),
            ))
            .friction(floor.friction[0])
            .friction_combine_rule(CoefficientCombineRule::Max)
            .restitution(0.0)
            .collision_groups(InteractionGroups::new(
                Group::from_bits_truncate(floor.contype),
                Group::from_bits_truncate(floor.conaffinity),
                InteractionTestMode::Or,
            ))
            .build();
        // Not attached to `ground`: that body is the multibody's root, and Rapier filters
        // contacts within one multibody.
        world.insert_collider(col, None);
    }
    any_contact
}

/// Step 7: Fluid drag sources: every link with an equivalent inertia box.
fn fluid_links(mdl: &RobotModel, fusion: &Fusion) -> Vec<FluidLink> {
    let link_body = &fusion.link_body;
    let mut fluid = Vec::new();
    if mdl.options.density > 0.0 || mdl.options.viscosity > 0.0 {
        for (l, link) in mdl.links.iter().enumerate() {
            if let Some(inertia_box) = InertiaBox::new(link.mass, link.principal_inertia) {
                let (b, in_body) = link_body[l];
                fluid.push(FluidLink {
                    body: b,
                    com_in_body: in_body.transform_point(to_vec(link.com)),
                    frame_in_body: in_body.rotation * to_rot(link.inertia_frame),
                    inertia_box,
                });
            }
        }
    }
    fluid
}
