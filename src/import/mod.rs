//! Importers: captures kept in other formats into physquant's capture MCAP.

pub mod frames;
pub mod r3d;
