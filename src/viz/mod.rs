//! Things to look at: side-view drawings of the robots (SVG, and GIF with the `cli` feature)
//! and SVG line plots of learning curves.

pub mod plot;
pub mod render;
