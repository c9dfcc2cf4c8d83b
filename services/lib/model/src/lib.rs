//! The physics of rollo: a sphere rolling without slip on a height-field
//! terrain, its Newton–Euler dynamics in minimum coordinates, the paper's
//! control laws (eqs 18 and 28), the hexacopter's rotors, and a plant to
//! simulate it all. The modules read like `MODEL.md`:
//!
//! - [`terrain`]: height fields and their jets (h and derivatives to third order);
//! - [`geometry`]: n, N, S₂, S₃, B, Ḃ, B_t, Ḃ_t, D and the concavity check;
//! - [`dynamics`]: M, g_n, drag, forward dynamics, contact force;
//! - [`control`]: the angular-velocity and trajectory laws and their references;
//! - [`allocation`]: rotor geometry and thrust allocation;
//! - [`plant`]: RK4 integration of the rolling sphere;
//! - [`simulation`]: the law in the loop with the plant, and the paper's scenarios.
//!
//! Pure: no IPC, no files, and no allocation in the per-step functions.

pub mod allocation;
pub mod control;
pub mod dynamics;
pub mod geometry;
pub mod governor;
pub mod identification;
pub mod noise;
pub mod plant;
pub mod robot;
pub mod simulation;
pub mod terrain;
