//! The dataset's JSON files, read as the commands read them. The first byte picks the
//! file (modulo 5); the rest is its text:
//! 0 `scene_gt.json` (`read_scene_gt`, then `check_gt_rotations` strict and repairing,
//!   and every pose), 1 `scene_camera.json` (`read_scene_camera`, then every entry's
//!   `intrinsics_of`), 2 `scene_gt_info.json`, 3 `models/models_info.json`,
//!   4 `models/keypoints.json` (`keypoints::read` after its existence check).
//! BOP's dataset-level `camera.json` has no target: ra6d does not read it.
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;
use ra6d::dataset::{bop, keypoints::Keypoints, results::RotationCheck};
use std::collections::BTreeMap;

fuzz_target!(|data: &[u8]| {
    let Some((&which, text)) = data.split_first() else {
        return;
    };
    match which % 5 {
        0 => {
            let path = common::file_with("scene_gt.json", text);
            if let Ok(gt) = bop::read_scene_gt(&path) {
                for list in gt.values() {
                    for g in list {
                        let _ = g.pose();
                    }
                }
                let _ = bop::check_gt_rotations(&path, &mut gt.clone(), RotationCheck::Strict);
                let mut fixed = gt;
                if bop::check_gt_rotations(&path, &mut fixed, RotationCheck::Repair).is_ok() {
                    for list in fixed.values() {
                        for g in list {
                            let _ = g.pose();
                        }
                    }
                }
            }
        }
        1 => {
            let path = common::file_with("scene_camera.json", text);
            if let Ok(cams) = bop::read_scene_camera(&path) {
                for (&im, c) in &cams {
                    let _ = c.intrinsics_of(&path, im);
                }
            }
        }
        2 => {
            let path = common::file_with("scene_gt_info.json", text);
            let _ = bop::read_scene_gt_info(&path);
        }
        3 => {
            let path = common::file_with("models_info.json", text);
            if let Ok(models) = bop::read_models_info(&path) {
                for m in models.values() {
                    let _ = m.is_symmetric();
                }
            }
        }
        _ => {
            let path = common::file_with("keypoints.json", text);
            let _: Result<BTreeMap<u32, Keypoints>, _> = bop::read_id_map(&path);
        }
    }
});
