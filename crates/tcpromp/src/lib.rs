#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod error;
pub mod io;

pub mod adapt;
pub mod check;
pub mod constraints;
pub mod demo;
pub mod generalize;
pub mod geometry;
pub mod metrics;
pub mod optimize;
pub mod progress;
pub mod promp;
pub mod robot;
pub mod ros;
pub mod scene;
pub mod timing;
pub mod trajectory;

pub use error::{Error, Result};
