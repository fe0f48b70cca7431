//! Float maps (attention, optical depth): `io::exr::read_float_map`, with its checks
//! (one layer, one channel, finite values).
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = common::file_with("000000.exr", data);
    let _ = ra6d::io::exr::read_float_map(&path);
});
