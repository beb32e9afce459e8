//! The recorder: every mission this service sees, to an MCAP file in a directory under a byte
//! budget. [`library`] decides (which file opens, closes, is deleted); [`seal`] makes a valid
//! file of one still being written or cut short by a crash.

pub mod library;
pub mod seal;
