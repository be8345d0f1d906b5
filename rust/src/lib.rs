//! oga-rs core: variable-gain contouring control for 5-axis machine tools
//! (T. Q. Duong, 2018). Pure Rust; the PyO3 layer lives in `bindings` and is
//! compiled only with the `python` feature (maturin builds it).

pub mod admissible;
pub mod arc_rows;
pub mod axis_loop;
pub mod best_fixed;
pub mod constraints;
pub mod contour;
pub mod differences;
pub mod drive;
pub mod errors;
pub mod feedrate;
pub mod friction;
pub mod gpc;
pub mod kinematics;
pub mod linear;
pub mod linear_screen;
pub mod machine;
pub mod memory;
pub mod objective;
pub mod oga;
pub mod optimise;
pub mod plain_numbers;
pub mod position_controller;
pub mod program;
pub mod progress;
pub mod rotary_path;
pub mod spline;
pub mod tool;
pub mod toolpath_checks;

pub use errors::{OgaError, Result};
pub use machine::{AxisId, Machine};

#[cfg(feature = "python")]
mod bindings;
