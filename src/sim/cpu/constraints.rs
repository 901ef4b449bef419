//! Step 2 of a substep on the CPU: one edge's XPBD projection, and the stretch relaxation of a
//! cloth that is done.

use super::{rest_height, v3};
use crate::cloth;
use crate::sim::layout::InstanceParams;
use crate::sim::model::*;
use crate::sim::scenario;
use glam::Vec3;

/// Rest length of the edges of `pass` in cloth `prm`, m (`solve.wgsl::pass_rest`): a cell edge
/// along the pass's direction (stretch), its diagonal (shear), or two edges (bending).
#[inline]
pub fn pass_rest(prm: &InstanceParams, pass: &cloth::ConstraintPass) -> f32 {
    let cell = if pass.along_y { prm.cell_y } else { prm.cell_x };
    match pass.kind {
        0 => cell,
        1 => prm.cell_diagonal,
        _ => 2.0 * cell,
    }
}

/// Step 2: one edge's XPBD projection (a single iteration, so the multiplier starts at zero), with
/// stiffness-proportional damping (Macklin et al. 2016, eq. 26) against the motion since the start
/// of the substep. `(kind, rest)`: the edge's kind and rest length, m. `q` holds the edge's ends
/// now, `x` at the start of the substep and `x0` at the start of the motion; `settling` is whether
/// the effector has lifted clear. Returns the new ends.
// Inlined into the substep loop whatever codegen unit it lands in: out of line it took twice the
// time (perf, 2026-12-18). Inlining changes no result: rustc does not contract floating point.
#[inline]
pub fn project_edge(
    prm: &InstanceParams,
    (kind, rest): (u32, f32),
    q: [Vec3; 2],
    x: [Vec3; 2],
    x0: [Vec3; 2],
    settling: bool,
    dt: f32,
) -> [Vec3; 2] {
    let [pa, pb] = q;
    let d = pa - pb;
    let l = d.length();
    if l < 1e-9 {
        return q;
    }
    let mut c = l - rest;
    let mut compliance = edge_compliance(prm, kind);
    if kind < 2 && c < 0.0 {
        // Compressed stretch or shear edge: resisted only below the length it had when the motion
        // started, so a cloth crumpled before it is slack until pulled out to its rest length.
        // (Bending stays elastic: a fold left by an earlier motion still tends to open.)
        // While settling, resisted (softly) below about the rest length too (`SETTLE_SLACK`).
        let slack = start_slack(x0, rest).max(slack_floor(rest, settling));
        if l >= slack {
            return q;
        }
        c = l - slack;
        compliance = compression_compliance(prm, settling);
    }
    let alpha = compliance / (dt * dt);
    let w = prm.inv_mass;
    let n = d / l;
    let (gamma, closing) = match edge_damping(prm, compliance, dt) {
        Some(gamma) => (gamma, n.dot((pa - x[0]) - (pb - x[1]))),
        None => (0.0, 0.0),
    };
    let dlambda = (-c - gamma * closing) / ((1.0 + gamma) * (w + w) + alpha);
    let corr = n * (w * dlambda);
    [pa + corr, pb - corr]
}

/// Compliance of an elastic edge of `kind` (0 stretch, 1 shear, 2 bending), m/N.
#[inline]
pub fn edge_compliance(prm: &InstanceParams, kind: u32) -> f32 {
    match kind {
        0 => prm.stretch_compliance,
        1 => prm.shear_compliance,
        _ => prm.bend_compliance,
    }
}

/// Compliance of a compressed stretch or shear edge, softer once the effector has lifted, m/N.
#[inline]
pub fn compression_compliance(prm: &InstanceParams, settling: bool) -> f32 {
    if settling {
        prm.settle_compression_compliance
    } else {
        prm.compression_compliance
    }
}

/// Stiffness-proportional damping of an edge of `compliance` in a substep of `dt` s, or `None`
/// where it is below DAMPING_MIN (then the edge is undamped).
#[inline]
pub fn edge_damping(prm: &InstanceParams, compliance: f32, dt: f32) -> Option<f32> {
    let gamma = compliance * prm.constraint_damping / dt;
    (gamma >= DAMPING_MIN).then_some(gamma)
}

/// An edge's length at the start of the motion (its ends `x0`), at most `rest`: a compressed
/// stretch or shear edge is slack down to it.
#[inline]
pub fn start_slack(x0: [Vec3; 2], rest: f32) -> f32 {
    (x0[0] - x0[1]).length().min(rest)
}

/// While settling, compression is resisted below [`SETTLE_SLACK`] of the rest length too.
#[inline]
pub fn slack_floor(rest: f32, settling: bool) -> f32 {
    if settling {
        SETTLE_SLACK * rest
    } else {
        0.0
    }
}

/// Stretch relaxation of one finished cloth `x` (strain limiting at rest, after Provot 1995):
/// `iterations` Gauss–Seidel sweeps over the stretch passes, each structural edge longer than
/// its rest length projected back to it (over-relaxed by [`RELAX_OMEGA`]), shorter ones left
/// alone, never below the table. Why: one solver iteration a substep leaves stiff cotton a few
/// percent stretched where static friction holds the solver's small corrections (README, known
/// limitations); a cloth at rest would have let it go. Moves particles by well under a millimetre.
pub fn relax_stretch(prm: &InstanceParams, x: &mut [[f32; 4]], iterations: u32) {
    let passes = cloth::passes();
    for _ in 0..iterations {
        for pass in passes.iter().filter(|p| p.kind == 0) {
            let rest = pass_rest(prm, pass);
            for &[a, b] in &pass.edges {
                let (pa, pb) = (v3(x[a as usize]), v3(x[b as usize]));
                let d = pa - pb;
                let l = d.length();
                let c = l - rest;
                if c > 0.0 {
                    let corr = d * (RELAX_OMEGA * 0.5 * c / l);
                    let (na, nb) = (pa - corr, pb + corr);
                    x[a as usize] = [na.x, na.y, na.z.max(rest_height(prm, a)), 1.0];
                    x[b as usize] = [nb.x, nb.y, nb.z.max(rest_height(prm, b)), 1.0];
                }
            }
        }
    }
}

/// Whether the effector has lifted clear of instance `prm` by the start of substep `step`: its
/// compression then turns soft (`settle_compression_compliance`).
#[inline]
pub fn settling(prm: &InstanceParams, step: u32, dt: f32) -> bool {
    step >= scenario::settle_step(prm, dt)
}
