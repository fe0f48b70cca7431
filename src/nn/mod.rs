//! The RA6D pose network (DESIGN.md §9): an FFB6D-style RGB-D network in burn 0.22.1,
//! its index pyramids, training (teacher, student, distillation) and inference (voting
//! and the least-squares pose fit).

pub mod config;
pub mod data;
pub mod infer;
pub mod model;
pub mod net;
pub mod pyramid;
pub mod train;
pub mod voting;

#[cfg(test)]
mod tests;
