//! The paper's reported results (docs/maths.md §8), for side-by-side comparison.
//!
//! Values as printed, in millimetres and degrees. Rows follow [`SPEEDS`].

/// The speeds of Tables 1–2, m/s.
pub const SPEEDS: [f64; 6] = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0];

/// Per-axis error of one method at one speed: x max, x RMS, y max, y RMS,
/// z max, z RMS, millimetres.
pub type AxisRow = [f64; 6];

/// Table 1a: inverse-matrix method, per axis, mm.
pub const TABLE_1_INVERSE_MATRIX: [AxisRow; 6] = [
    [10.4, 3.2, 19.4, 6.2, 94.9, 31.3],
    [50.2, 24.6, 102.8, 34.2, 389.3, 168.4],
    [87.5, 49.6, 175.0, 67.6, 556.7, 326.3],
    [129.1, 74.3, 253.7, 100.2, 830.6, 485.0],
    [173.3, 96.9, 338.7, 130.7, 1128.0, 646.0],
    [213.6, 122.6, 398.5, 163.1, 1306.0, 792.2],
];

/// Table 1b: geometric method, per axis, mm.
pub const TABLE_1_GEOMETRIC: [AxisRow; 6] = [
    [8.6, 3.3, 19.4, 5.2, 22.7, 5.2],
    [24.5, 8.8, 29.3, 10.6, 42.5, 19.7],
    [36.1, 16.4, 43.0, 19.0, 74.0, 38.4],
    [56.9, 24.2, 54.6, 28.5, 107.3, 57.6],
    [81.6, 33.3, 77.1, 36.9, 143.0, 75.8],
    [97.3, 39.2, 93.7, 45.7, 172.9, 96.0],
];

/// Position and heading error of one method at one speed: P max (mm),
/// P RMS (mm), ψ max (°), ψ RMS (°).
pub type PoseRow = [f64; 4];

/// Table 2, geometric method columns.
pub const TABLE_2_GEOMETRIC: [PoseRow; 6] = [
    [12.20, 8.53, 1.3685, 0.4135],
    [30.04, 24.00, 1.4118, 0.434],
    [55.62, 46.22, 1.3991, 0.4841],
    [84.17, 68.13, 1.3116, 0.5128],
    [109.25, 90.09, 1.3066, 0.579],
    [129.73, 113.20, 1.7048, 0.7102],
];

/// Table 2, the paper's EKF columns.
pub const TABLE_2_EKF: [PoseRow; 6] = [
    [20.24, 4.02, 1.5975, 0.4144],
    [21.14, 6.58, 1.6506, 0.3958],
    [29.85, 13.81, 1.1538, 0.4168],
    [24.78, 13.97, 1.0414, 0.4112],
    [41.21, 24.82, 1.1995, 0.4459],
    [35.63, 22.82, 1.6093, 0.5348],
];

mod comparison;

pub use comparison::{Cell, Comparison};
