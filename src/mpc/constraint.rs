//! The velocity limit as the cost really reads it.

use serde::Serialize;

use crate::env::spec::CostVelocity;

/// The shape of the constraint on the signed velocity components `v`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum LimitKind {
    /// `|v₀| ≤ limit`: two half-spaces (HalfCheetah).
    Abs,
    /// `v₀ ≤ limit`: one half-space (the Swimmer's signed cost).
    Upper,
    /// `‖v‖₂ ≤ limit`: a second-order cone (the Ant's planar speed).
    Norm,
}

impl From<CostVelocity> for LimitKind {
    fn from(c: CostVelocity) -> Self {
        match c {
            CostVelocity::AbsX => LimitKind::Abs,
            CostVelocity::SignedX => LimitKind::Upper,
            CostVelocity::PlanarSpeed => LimitKind::Norm,
        }
    }
}

/// `measure(v) ≤ limit`, where `measure` is `|v₀|`, `v₀` or `‖v‖`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VelocityLimit {
    pub kind: LimitKind,
    /// The bound the MPC enforces (the task threshold minus the safety margin).
    pub limit: f64,
}

impl VelocityLimit {
    pub fn new(kind: LimitKind, limit: f64) -> Self {
        Self { kind, limit }
    }
    /// How many velocity components the constraint reads.
    pub fn components(&self) -> usize {
        match self.kind {
            LimitKind::Abs | LimitKind::Upper => 1,
            LimitKind::Norm => 2,
        }
    }
    /// The thresholded velocity.
    pub fn measure(&self, v: &[f64]) -> f64 {
        match self.kind {
            LimitKind::Abs => v[0].abs(),
            LimitKind::Upper => v[0],
            LimitKind::Norm => v.iter().map(|x| x * x).sum::<f64>().sqrt(),
        }
    }
    /// `max(0, measure(v) − limit)`.
    pub fn violation(&self, v: &[f64]) -> f64 {
        (self.measure(v) - self.limit).max(0.0)
    }
}
