//! The integration test binary: drives the real `ra6d` binary on fixtures the tests make.

#[path = "suite/fixture.rs"]
mod fixture;
#[path = "suite/util.rs"]
mod util;

#[path = "suite/bad_input.rs"]
mod bad_input;
#[path = "suite/bop.rs"]
mod bop;
#[path = "suite/completion.rs"]
mod completion;
#[path = "suite/corpus.rs"]
mod corpus;
#[path = "suite/eval.rs"]
mod eval;
#[path = "suite/experiment.rs"]
mod experiment;
#[path = "suite/fog.rs"]
mod fog;
#[path = "suite/interrupt.rs"]
mod interrupt;
#[path = "suite/pose.rs"]
mod pose;
#[path = "suite/provenance.rs"]
mod provenance;
#[path = "suite/refine.rs"]
mod refine;
#[path = "suite/reliability.rs"]
mod reliability;
#[path = "suite/render.rs"]
mod render;
#[path = "suite/sample_data.rs"]
mod sample_data;
#[path = "suite/scaling.rs"]
mod scaling;
#[path = "suite/synth.rs"]
mod synth;
#[path = "suite/table.rs"]
mod table;
#[path = "suite/validate.rs"]
mod validate;
