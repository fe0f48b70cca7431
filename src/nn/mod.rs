//! The RA6D pose network (DESIGN.md §9): an FFB6D-style RGB-D network in burn 0.22.1,
//! its index pyramids, training (teacher, student, distillation) and inference (voting
//! and the least-squares pose fit).

pub mod config;
pub mod crop;
pub mod data;
pub mod fill;
pub mod infer;
pub mod model;
pub mod net;
pub mod pyramid;
pub mod train;
pub mod voting;

#[cfg(test)]
mod tests;

/// The compute device by name: `cpu` (burn's Flex backend) or `cuda` (a GPU through
/// burn's CUDA backend; needs the `cuda` cargo feature).
pub fn device(name: &str) -> crate::Result<burn::tensor::Device> {
    match name {
        "cpu" => Ok(burn::tensor::Device::flex()),
        #[cfg(feature = "cuda")]
        "cuda" => Ok(burn::tensor::Device::cuda(0)),
        #[cfg(not(feature = "cuda"))]
        "cuda" => Err(crate::Error::setting(
            "device",
            "cuda: this build has no CUDA support (build with the cargo feature cuda)",
        )),
        other => Err(crate::Error::setting(
            "device",
            format!("expected cpu or cuda, got \"{other}\""),
        )),
    }
}
