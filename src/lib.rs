//! # ra6d
//!
//! Robust 6D object pose estimation in aerosol environments (steam, fog, smoke), after
//! the RA6D method: a dehazing network's attention map marks where depth cannot be
//! trusted, becomes the 10th channel of an Attention-Guided Point cloud (AGP), and an
//! FFB6D-style RGB-D pose network for aerosol frames learns by feature distillation
//! from a network trained on clean frames.
//!
//! This crate is the library under the `ra6d` command line. It knows nothing of
//! terminals: functions take arrays or paths, return structs, and report progress
//! through [`progress::Progress`].
//!
//! Units and frames follow BOP: model coordinates and translations in millimetres,
//! `x_cam = R·x_model + t`, depth PNGs × `depth_scale` = mm, intrinsics as `cam_K`.
#![deny(missing_docs)]

pub mod agp;
pub mod attention;
pub mod batch;
pub mod camera;
pub mod completion;
pub mod composite;
pub mod correlate;
pub mod dataset;
pub mod error;
pub mod experiment;
pub mod fog;
pub mod geometry;
pub mod image;
pub mod io;
pub mod metrics;
pub mod nn;
pub mod progress;
pub mod refine;
pub mod report;
pub mod seed;
pub mod stats;
pub mod synth;

pub use error::{Error, Result};
