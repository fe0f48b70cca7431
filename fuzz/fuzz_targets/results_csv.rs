//! BOP results CSVs, as `eval --predictions` and `refine` read them:
//! `dataset::results::read_estimates`, strict and with `--fix-rotations`.
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;
use ra6d::dataset::results::{read_estimates, RotationCheck};

fuzz_target!(|data: &[u8]| {
    let path = common::file_with("predictions.csv", data);
    let _ = read_estimates(&path, RotationCheck::Strict);
    let _ = read_estimates(&path, RotationCheck::Repair);
});
