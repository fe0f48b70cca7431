//! Geometry: rigid poses, triangle meshes and the measurements taken on them.
//!
//! Units follow BOP: model coordinates and translations in millimetres, rotations as
//! 3×3 matrices mapping model frame to camera frame (`x_cam = R·x_model + t`).

pub mod kabsch;
pub mod mesh;
pub mod nearest;
pub mod pose;

pub use kabsch::{kabsch, robust_kabsch};
pub use mesh::Mesh;
pub use pose::Pose;
