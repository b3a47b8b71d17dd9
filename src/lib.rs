//! physquant: replay RGB-D captures stored as MCAP through the PhysQuantAgent mass-estimation
//! pipeline and inspect every stage.
//!
//! Data flow: [`capture`] reads an MCAP file into RGB-D frames; `pipeline` runs the stages
//! (sample, detect, scale, fuse, mass, prompt images, VLM) as plain functions; `viewer` and
//! `results` record each stage's output to Rerun and to a run MCAP. See ARCHITECTURE.md.

pub mod capture;
pub mod cli;
pub mod draw;
pub mod geometry;
pub mod import;
pub mod inspect;
pub mod mcapio;
pub mod pipeline;
pub mod progress;
pub mod replay;
pub mod results;
pub mod synth;
pub mod viewer;
pub mod vlm;
pub mod warnings;
