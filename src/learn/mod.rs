//! Learning: MAPPO / MAPPO-Lagrangian and the dynamics predictor (dfdx). Not implemented yet:
//! it arrives with its own issue; nothing here pretends to work.
