//! MCAP adapters: the streaming random-access reader and the writer physquant uses for every
//! file it produces.

pub mod read;
pub mod records;
pub mod write;

pub use read::{McapSource, Message, MsgLoc, ReadError};
pub use write::McapOut;
