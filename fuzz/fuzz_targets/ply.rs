//! PLY meshes: `io::mesh::load_mesh` is `ply::read_ply` (read the file, `parse_ply`) and
//! `mesh_from_ply`; the same two calls on the bytes. Err is a refusal; only a panic,
//! an abort, a hang or running out of memory is a finding.
#![no_main]

use libfuzzer_sys::fuzz_target;
use ra6d::io::{mesh, ply};
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz/obj_000001.ply");
    if let Ok(p) = ply::parse_ply(data, path) {
        let _ = mesh::mesh_from_ply(&p, path);
    }
});
