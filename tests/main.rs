//! The integration tests, as one test binary (one link of the library instead of one per
//! file). Each module is one area; `cargo test --release --test physquant <area>::` runs one.

mod common;

mod architecture;
mod bad_inputs;
mod cli;
mod clutter;
mod contracts_doc;
mod damage;
mod diff;
mod eval;
mod golden;
mod grasp;
mod grounding;
mod import;
mod mcap_conformance;
mod openapi;
mod real_fixtures;
mod recordings;
mod replay;
mod segmentation;
mod signals;
mod viewer;
mod vlm_backends;
mod vlm_replay;
