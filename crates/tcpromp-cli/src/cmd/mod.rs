//! One module per subcommand: its arguments and its `run`.

pub mod adapt;
pub mod check;
pub mod common;
pub mod constraints;
pub mod demo;
pub mod encode;
pub mod experiment;
pub mod fk;
pub mod generalize;
pub mod ik;
pub mod ik_path;
pub mod optimize;
pub mod progress;
pub mod sample;
pub mod scene;
