//! `experiment`'s plans: `Plan::load` is `read_to_string` (non-UTF-8 is refused there)
//! and `Plan::parse`; then what `--dry-run` asks of a plan that parsed: every step's
//! command line (`argv`), and the steps downstream of each (`--force`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use ra6d::experiment::Plan;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(plan) = Plan::parse(text, Path::new("fuzz/plan.toml")) {
        for i in 0..plan.steps.len() {
            let _ = plan.argv(Path::new("study"), i);
            let _ = plan.downstream(i);
            let _ = plan.find(&plan.steps[i].id);
        }
    }
});
