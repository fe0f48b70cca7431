//! PNG frames: the same file through every PNG reader the commands use —
//! `read_depth` (16-bit single-channel depth), `read_rgb` (8-bit RGB), `read_mask`
//! (masks) and `read_any` (`validate`'s).
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;
use ra6d::io::png;

fuzz_target!(|data: &[u8]| {
    let path = common::file_with("000000.png", data);
    if let Ok(d) = png::read_depth(&path, 0.1) {
        let s = d.size();
        if s.area() > 0 {
            let _ = d.mm(s.width - 1, s.height - 1);
        }
    }
    let _ = png::read_rgb(&path);
    let _ = png::read_mask(&path);
    let _ = png::read_any(&path);
});
