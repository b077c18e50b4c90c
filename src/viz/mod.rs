//! Things to look at: side-view drawings of the robots (SVG, and GIF with the `cli` feature)
//! and SVG line plots; [`curves`]: the learning curves of training runs and predictor fits (the
//! learner records numbers, this layer draws them).

pub mod curves;
pub mod plot;
pub mod render;
