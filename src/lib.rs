//! physquant: replay RGB-D captures stored as MCAP through the PhysQuantAgent mass-estimation
//! pipeline and inspect every stage.
//!
//! The house, bottom to top (dependencies point down only):
//! - [`geometry`] and [`contracts`]: math on pixels and points; the typed records every stage
//!   takes and gives, and what is written of them. [`draw`] rasterises.
//! - [`pipeline`]: the method as an ordered list of stages; it sees frames through
//!   [`pipeline::FrameSource`], models through [`pipeline::agent::Model`], and hands every
//!   output to [`pipeline::Recorder`]s.
//! - Adapters at the edges: [`mcapio`] and [`capture`] (MCAP in), [`viewer`] (Rerun),
//!   [`results`] (the run file), [`vlm`] (model HTTP), [`import`], [`synth`], [`inspect`].
//! - [`cli`] on top: arguments, settings resolved once, one module per command.
//!
//! ARCHITECTURE.md has the codemap and the invariants.

pub mod capture;
pub mod cli;
pub mod contracts;
pub mod diff;
pub mod draw;
pub mod eval;
pub mod geometry;
pub mod import;
pub mod inspect;
pub mod interrupt;
pub mod mcapio;
pub mod pipeline;
pub mod plot;
pub mod results;
pub mod synth;
pub mod trial;
pub mod viewer;
pub mod vlm;
