//! The replay pipeline: stages as plain functions with typed inputs and outputs.

pub mod sample;
