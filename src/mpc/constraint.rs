//! The velocity limit as the cost really reads it.

use serde::Serialize;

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

/// `measure(v) ≤ limit`, where `measure` is `|v₀|`, `v₀` or `‖v‖`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VelocityLimit {
    /// Which measure of `v` is bounded.
    pub kind: LimitKind,
    /// The bound the MPC enforces (the task threshold minus the safety margin).
    pub limit: f64,
}

impl VelocityLimit {
    /// `measure(v) ≤ limit` for this kind of measure.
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

/// `low ≤ s[index] ≤ high` on every predicted state of the horizon (the state after each stage's
/// action): a linear bound on one state component, e.g. the Ant's torso height band
/// `0.2 ≤ z ≤ 1.0` that ends its episode. Either side may be infinite (no bound).
///
/// In JSON (`MpcSettings::state_bounds`, `mpc_settings.json`) a missing or null side is
/// unbounded:
///
/// ```
/// use deepsafempc::mpc::StateBound;
///
/// let band: StateBound = serde_json::from_str(r#"{"index": 0, "low": 0.2, "high": 1.0}"#).unwrap();
/// assert_eq!(band, StateBound::new(0, 0.2, 1.0));
/// let floor: StateBound = serde_json::from_str(r#"{"index": 3, "low": -0.5}"#).unwrap();
/// assert_eq!(floor.high, f64::INFINITY);
/// assert!(floor.check(2).is_err(), "index 3 is outside a 2-dimensional state");
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateBound {
    /// Index into the model's state vector.
    pub index: usize,
    /// `null` or absent in JSON: no lower bound.
    #[serde(
        default = "neg_inf",
        serialize_with = "inf_as_null::serialize",
        deserialize_with = "inf_as_null::low"
    )]
    pub low: f64,
    /// `null` or absent in JSON: no upper bound.
    #[serde(
        default = "pos_inf",
        serialize_with = "inf_as_null::serialize",
        deserialize_with = "inf_as_null::high"
    )]
    pub high: f64,
}

fn neg_inf() -> f64 {
    f64::NEG_INFINITY
}
fn pos_inf() -> f64 {
    f64::INFINITY
}

/// JSON has no infinity: an absent side is written as `null`.
mod inf_as_null {
    use serde::{Deserialize, Deserializer, Serializer};
    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        if x.is_finite() {
            s.serialize_f64(*x)
        } else {
            s.serialize_none()
        }
    }
    pub fn low<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NEG_INFINITY))
    }
    pub fn high<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
    }
}

impl StateBound {
    /// `low ≤ s[index] ≤ high`; unchecked (see [`StateBound::check`]).
    pub fn new(index: usize, low: f64, high: f64) -> Self {
        Self { index, low, high }
    }
    /// `max(0, s − high, low − s)`.
    pub fn violation(&self, state: &[f64]) -> f64 {
        let s = state[self.index];
        (s - self.high).max(self.low - s).max(0.0)
    }
    /// Checks the bound against a state dimension: index in range, `low < high`, not both
    /// sides infinite.
    pub fn check(&self, state_dim: usize) -> Result<(), String> {
        let b = self;
        if b.index >= state_dim {
            return Err(format!(
                "state bound on index {} but the state has {state_dim} entries",
                b.index
            ));
        }
        let ordered = b.low < b.high;
        if !ordered || (b.low.is_infinite() && b.high.is_infinite()) {
            return Err(format!(
                "state bound on index {}: need low < high with at least one finite side, got [{}, {}]",
                b.index, b.low, b.high
            ));
        }
        if b.low == f64::INFINITY || b.high == f64::NEG_INFINITY {
            return Err(format!("state bound on index {}: empty", b.index));
        }
        Ok(())
    }
}
