//! Solver constants that the WGSL kernels and the CPU reference share: one definition each, emitted
//! into every simulation shader by [`wgsl_constants`].

use crate::cloth::{self, EFFECTOR_RADIUS};

/// Particles at a check farther than this from a finite number are flagged non-finite, m.
pub const FINITE_LIMIT: f32 = 1.0e6;

/// Particles farther than this from the effector's centre cannot belong to a triangle it touches:
/// its radius, the contact thickness allowance (≤ 2 mm) and a cell diagonal, m (`cell`: the
/// cloth's longer cell edge, m; `InstanceParams::effector_reach`).
pub fn effector_reach(cell: f32) -> f32 {
    EFFECTOR_RADIUS + 0.002 + 1.5 * cell
}

/// Particles within this many grid steps of each other (in both i and j) never self-collide: a
/// tight crease brings them closer than the self-collision distance, and pushing them apart would
/// stretch the crease open.
pub const SELF_EXCLUDE: i32 = 2;

/// Edges with an end this close to the effector's centre are "at the grip" for the health
/// measurements (`InstanceState::max_strain_off_grip`): the sphere, its contact thickness and one
/// cell (the longer edge), m.
pub fn grip_zone(cell: f32) -> f32 {
    EFFECTOR_RADIUS + 0.0005 + cell
}

/// Slack of the effector tethers, m.
pub const TETHER_SLACK: f32 = 0.0005;

/// Sideways reach of a particle's share of its layer, m: a little over half a cell diagonal (of
/// the longer edge `cell`, m), so the shares of a flat layer cover it without gaps.
pub fn layer_reach(cell: f32) -> f32 {
    0.75 * cell
}

/// Side of one self-collision hash cell for a cloth whose layer shares reach `layer_reach`
/// sideways, m: the farthest a layer test reaches (the most there may be between layers along
/// the normal, 3 mm, and `layer_reach` sideways) plus the drift of both particles of a pair since
/// the grid was built, so a 3×3 cell query finds every close pair; never below
/// [`cloth::HASH_CELL`] (the paper's 4 mm cells give 5.24 mm, so it is that).
pub fn hash_cell(layer_reach: f32) -> f32 {
    cloth::HASH_CELL.max(0.003f32.hypot(layer_reach) + 2.0 * cloth::GRID_DRIFT)
}

/// Smallest stiffness-proportional damping factor (compliance × damping / dt) applied. Below it
/// (stretch, shear and the push's compression: 5e-6 to 5e-5 at the defaults) the term changes a
/// correction by less than that fraction, so it is dropped, and the GPU skips the two loads it
/// needs: a fifth of the constraint kernel's time on lavapipe.
pub const DAMPING_MIN: f32 = 1e-3;

/// Over-relaxation of the stretch relaxation at rest (`cpu::relax_stretch`). Over 256 pushes the
/// worst stretch left after 40 sweeps is 0.00 % at 1.8 and 1.6 % at 1.0 (which needs ~150 sweeps);
/// an overshoot only shortens an edge, which the tension-only projection leaves, as cloth buckles.
pub const RELAX_OMEGA: f32 = 1.8;

/// While a cloth settles, its stretch and shear edges resist compression (softly) below this share
/// of their rest length, whatever length they started the motion at. A cloth pushed from flat
/// starts every edge at about its rest length, so this changes nothing there; a cloth crumpled by
/// an earlier motion would otherwise lose that resistance wherever it was compressed, and each
/// later motion would ratchet its creases tighter (restarting a settled two-push cloth with no
/// contact at all crossed layers in 69 of 400 where one push crossed 20; docs/experiments.md).
pub const SETTLE_SLACK: f32 = 0.999;

/// Share of a lifting drag over which the grip rises to its height (`InstanceParams::grip_lift`),
/// and at the end over which it lays the material down again.
pub const LIFT_RAMP: f32 = 0.25;

/// The solver constants above as WGSL source.
pub fn wgsl_constants() -> String {
    format!(
        "const FINITE_LIMIT: f32 = {FINITE_LIMIT:e};\nconst TETHER_SLACK: f32 = {TETHER_SLACK:e};\nconst SELF_EXCLUDE: i32 = {SELF_EXCLUDE};\nconst DAMPING_MIN: f32 = {DAMPING_MIN:e};\nconst RELAX_OMEGA: f32 = {RELAX_OMEGA:e};\nconst SETTLE_SLACK: f32 = {SETTLE_SLACK:e};\nconst LIFT_RAMP: f32 = {LIFT_RAMP:e};\n"
    )
}
