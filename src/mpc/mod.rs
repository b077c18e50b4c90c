//! SQP model-predictive control over a `Dynamics` trait (Clarabel). Not implemented yet: it
//! arrives with its own issue; nothing here pretends to work.
