//! The cloth: its grid, its constraint stencil, its material and the one source of truth for the
//! constants the shaders share (see [`wgsl_constants`]).
//!
//! World frame: metres, z up, the table is the plane z = 0, the flat cloth is centred on the origin
//! with particle (0, 0) at its bottom-left corner (-x, -y). Every cloth has GRID_N × GRID_N
//! particles; its size ([`Material::size`], 10 cm square by default) sets the cells between them.

pub mod footprint;
pub mod mesh;

use serde::{Deserialize, Serialize};

/// Particles along one side of the cloth.
pub const GRID_N: u32 = 26;
/// Particles per cloth.
pub const PARTICLES: u32 = GRID_N * GRID_N;
/// Side of the paper's square cloth, m (10 cm): the default [`Material::size`].
pub const SIZE: f32 = 0.10;
/// Edge of one grid cell of the paper's cloth, m (4 mm).
pub const CELL: f32 = SIZE / (GRID_N - 1) as f32;
/// Sides a cloth may have, m: below 7 cm the cells (2.8 mm) come near the 3 mm between layers, so
/// a crease would fight its own grid neighbours; above 12.5 cm the cloth outgrows the hash grid
/// ([`HASH_DIM`] cells of `sim::model::hash_cell`). So a rectangle is at most 1.8 times as long
/// as it is wide.
pub const SIDE_RANGE: [f32; 2] = [0.07, 0.125];

/// Edges of one grid cell along x and along y of a flat cloth `size` wide and high, m.
pub fn cell_of(size: [f32; 2]) -> [f32; 2] {
    [size[0] / (GRID_N - 1) as f32, size[1] / (GRID_N - 1) as f32]
}

/// Radius of the spherical end effector, m (3 mm).
pub const EFFECTOR_RADIUS: f32 = 0.003;
/// Triangles per cloth (two right triangles per cell).
pub const TRIANGLES: u32 = 2 * (GRID_N - 1) * (GRID_N - 1);

/// How far a particle may drift sideways from where it was when the self-collision hash grid was
/// built and still find every layer within reach, m. The grid is rebuilt every
/// `SimConfig::layer_grid_interval` layer passes; the push moves the cloth 0.15 mm a substep.
pub const GRID_DRIFT: f32 = 0.0005;
/// Side of one hash cell for layer separation in the paper's cloth, and the least any cloth has,
/// m: the farthest a layer test reaches (3 mm along the normal and 3 mm sideways: 4.24 mm) plus the
/// drift of both particles of a pair since the rebuild, so a 3×3 cell query around the cell a
/// particle was in finds every close pair. A cloth with cells over 4 mm reaches farther sideways
/// and has wider hash cells (`sim::model::hash_cell`, `InstanceParams::hash_cell`). At most 6 mm for
/// 4 mm cells, or a flat cloth's particles would see more than their grid neighbours and all queue
/// for the layer gather.
pub const HASH_CELL: f32 = 0.00525;
/// Hash cells along x and y. Positions wrap (modulo), so far particles only cost a distance test;
/// 24 cells (126 mm at the paper's cell, 139 mm at the widest) cover the cloth, so the flat cloth's
/// opposite edges do not meet across the wrap, and a small grid keeps the per-cloth memory, and
/// with it the cache misses of large batches, down.
pub const HASH_DIM: u32 = 24;
/// Particle slots per hash cell. More particles than this in one cell is reported as overflow: the
/// particles left out are then chosen by the GPU's atomic order, and the run is no longer
/// guaranteed to be bit-reproducible.
pub const HASH_CAPACITY: u32 = 24;
/// Layer candidates one particle keeps between grid rebuilds: the particles of other layers
/// within one hash cell sideways when the grid was built (typically 1–8; at most 32 over every
/// rebuild of 100 pushes of seed 1, more than 30 three times). The layer passes until the next
/// rebuild test these only, instead of scanning the 3×3 cells (about 40 particles, most of them
/// its own grid neighbours). More than this is reported as overflow, as for a hash cell: the
/// GPU then keeps the first in its atomic order and the CPU reference the lowest indices, so the
/// run is no longer bit-reproducible nor equal to the reference.
pub const LAYER_LIST_CAPACITY: u32 = 38;
/// 32-bit words per layer list: its length, then its particle indices two to a word (16 bits
/// each: a cloth's index fits).
pub const LAYER_LIST_WORDS: u32 = 1 + LAYER_LIST_CAPACITY.div_ceil(2);

/// Distance-constraint families as (di, dj, kind): an edge joins particle (i, j) to
/// (i + di, j + dj). Kind 0 = stretch (structural edges), 1 = shear (both cell diagonals),
/// 2 = bending (distance across two cells). Each particle meets 12 of these edges.
pub const CONSTRAINT_FAMILIES: [(i32, i32, u32); 6] =
    [(2, 0, 2), (0, 2, 2), (1, 1, 1), (1, -1, 1), (1, 0, 0), (0, 1, 0)];

/// Edges of all the families together (each family has (N − |di|)(N − |dj|) of them).
pub const EDGES: u32 = {
    let n = GRID_N as i32;
    let mut total = 0;
    let mut k = 0;
    while k < CONSTRAINT_FAMILIES.len() {
        let (di, dj, _) = CONSTRAINT_FAMILIES[k];
        total += (n - di.abs()) * (n - dj.abs());
        k += 1;
    }
    total as u32
};

/// One Gauss–Seidel pass: edges of one kind that share no particle, so a GPU can project them all
/// at once, in place, and in any order, with the same result.
#[derive(Clone, Debug, PartialEq)]
pub struct ConstraintPass {
    pub kind: u32,
    /// Stretch and bending edges: whether they run along y (else x). Unused by shear.
    pub along_y: bool,
    /// Particle index pairs within one cloth.
    pub edges: Vec<[u32; 2]>,
}

/// The constraint passes of one substep, in solve order: bending, shear, then stretch (the
/// stiffest last, so it is the best satisfied). Each family is split into two colours by the
/// parity of its start along the edge's direction (in blocks of two cells for bending).
pub fn constraint_passes() -> Vec<ConstraintPass> {
    let n = GRID_N as i32;
    let mut passes = Vec::new();
    for &(di, dj, kind) in CONSTRAINT_FAMILIES.iter() {
        let along_y = di == 0;
        for colour in 0..2 {
            let mut edges = Vec::new();
            for j in 0..n {
                for i in 0..n {
                    let (bi, bj) = (i + di, j + dj);
                    if bi < 0 || bj < 0 || bi >= n || bj >= n {
                        continue;
                    }
                    let along = if di != 0 { i } else { j };
                    let block = if kind == 2 { 2 } else { 1 };
                    if (along / block) % 2 != colour {
                        continue;
                    }
                    edges.push([particle_index(i as u32, j as u32), particle_index(bi as u32, bj as u32)]);
                }
            }
            passes.push(ConstraintPass { kind, along_y, edges });
        }
    }
    passes
}

/// [`constraint_passes`], built once per process (the CPU reference reads them every substep).
pub fn passes() -> &'static [ConstraintPass] {
    static PASSES: std::sync::OnceLock<Vec<ConstraintPass>> = std::sync::OnceLock::new();
    PASSES.get_or_init(constraint_passes)
}

/// Index of particle (i, j): i along x (column), j along y (row).
pub fn particle_index(i: u32, j: u32) -> u32 {
    j * GRID_N + i
}

/// Triangle list of one cloth, counter-clockwise seen from +z: each cell (i, j) is split along its
/// (i, j)–(i+1, j+1) diagonal into two isosceles right triangles.
pub fn triangles() -> Vec<[u32; 3]> {
    let mut t = Vec::with_capacity(TRIANGLES as usize);
    for j in 0..GRID_N - 1 {
        for i in 0..GRID_N - 1 {
            let a = particle_index(i, j);
            let b = particle_index(i + 1, j);
            let c = particle_index(i + 1, j + 1);
            let d = particle_index(i, j + 1);
            t.push([a, b, c]);
            t.push([a, c, d]);
        }
    }
    t
}

/// Triangles of the refined surface the smooth renderer draws: the particle grid with `sub` vertices
/// a cell along each side (`(GRID_N − 1)·sub + 1` a row), split along the same diagonals as
/// [`triangles`]. `sub` = 1 is [`triangles`] itself.
pub fn refined_triangles(sub: u32) -> Vec<[u32; 3]> {
    let n = (GRID_N - 1) * sub + 1;
    let mut t = Vec::with_capacity((2 * (n - 1) * (n - 1)) as usize);
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let (a, b, c, d) = (j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i);
            t.push([a, b, c]);
            t.push([a, c, d]);
        }
    }
    t
}

/// A deterministic per-particle value in [0, 1): the cloth's weave "texture". Mirrored bit for bit
/// by `texture01` in `src/sim/gpu/common.wgsl`.
pub fn texture01(p: u32) -> f32 {
    let mut x = p.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    x = ((x >> ((x >> 28) + 4)) ^ x).wrapping_mul(277_803_737);
    x = (x >> 22) ^ x;
    (x >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// Material of one cloth instance. Compliances are XPBD compliances of distance constraints (the
/// inverse of a spring stiffness), m/N; 0 is perfectly stiff.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Material {
    /// Width (along x) and height (along y) of the flat cloth, m, each within [`SIDE_RANGE`].
    pub size: [f32; 2],
    /// Areal mass density, kg/m². Light cotton is 0.1–0.15.
    pub areal_density: f32,
    /// Gravitational acceleration, m/s² (acts along −z).
    pub gravity: f32,
    /// Compliance of structural edges, m/N.
    pub stretch_compliance: f32,
    /// Compliance of the cell diagonals, m/N.
    pub shear_compliance: f32,
    /// Compliance of the two-cell distance constraints that resist bending, m/N.
    pub bend_compliance: f32,
    /// Compliance of stretch and shear edges while compressed and the effector is in play, m/N.
    /// Stiff by default: a cloth that may shrink in its plane while pushed stores the push as
    /// compression, where a stiff one has to buckle and fold. Compression is measured from the
    /// shorter of the rest length and the edge's length when the motion started, so a cloth
    /// crumpled by an earlier motion is slack until pulled out to its rest length.
    pub compression_compliance: f32,
    /// Compliance of compressed edges once the effector has lifted clear, m/N. Cotton's yarns
    /// rub and stay put: compression a push leaves in the weave does not push back. With the
    /// push's stiff compression instead, the crushed material expands once the effector lets go
    /// and drives the corner back (docs/experiments.md: 241 of 256 corners within 5 mm at 1 m/N).
    pub settle_compression_compliance: f32,
    /// Linear velocity damping rate, 1/s: air drag and the weave's internal friction. 20/s keeps a
    /// released fold from springing back and flapping (docs/experiments.md).
    pub damping: f32,
    /// Damping of the distance constraints (XPBD stiffness-proportional damping), s. Compliant
    /// constraints are springs: undamped, bending and compression ring at ~50 Hz for ever.
    /// About 2·√(mass·compliance) damps them critically.
    pub constraint_damping: f32,
    /// Half the cloth's thickness, m: particle centres rest this high above the table.
    pub thickness: f32,
    /// Height variation of the weave, m: each particle rests up to this much higher. A perfectly
    /// planar cloth on a plane can never leave it, so without it compression never buckles into folds.
    pub roughness: f32,
    /// Distance kept between two layers of the same cloth, m (the thickness of a fold).
    pub self_distance: f32,
    /// Friction coefficient between touching layers of the cloth (a fold on the cloth below).
    pub self_friction: f32,
    /// Static and kinetic friction coefficients, cloth on table. The defaults (1.1, 0.9) are
    /// cotton on a rubber mat or felt; at 0.8/0.6 (bare wood) most pushes under 2 cm spring back
    /// once the effector lifts.
    pub table_static_friction: f32,
    pub table_kinetic_friction: f32,
    /// Static and kinetic friction coefficients, effector on cloth.
    pub effector_static_friction: f32,
    pub effector_kinetic_friction: f32,
}

impl Default for Material {
    fn default() -> Self {
        Self {
            size: [SIZE, SIZE],
            areal_density: 0.12,
            gravity: 9.81,
            stretch_compliance: 1e-6,
            shear_compliance: 1e-5,
            bend_compliance: 2.0,
            compression_compliance: 1e-6,
            settle_compression_compliance: 1.0,
            damping: 20.0,
            constraint_damping: 0.005,
            thickness: 0.0005,
            roughness: 0.00005,
            self_distance: 0.003,
            self_friction: 0.5,
            table_static_friction: 1.1,
            table_kinetic_friction: 0.9,
            effector_static_friction: 1.0,
            effector_kinetic_friction: 0.8,
        }
    }
}

impl Material {
    /// Mass of one particle, kg.
    pub fn particle_mass(&self) -> f32 {
        self.areal_density * self.size[0] * self.size[1] / PARTICLES as f32
    }

    /// Area of the flat cloth, m².
    pub fn area(&self) -> f32 {
        self.size[0] * self.size[1]
    }

    /// Edges of one grid cell along x and along y, m.
    pub fn cell(&self) -> [f32; 2] {
        cell_of(self.size)
    }

    /// The longer of the two cell edges, m: what the cell-sized reaches are made of.
    pub fn longer_cell(&self) -> f32 {
        let [x, y] = self.cell();
        x.max(y)
    }

    /// Diagonal of one grid cell, m (in a square cell its edge times √2, as it always was).
    pub fn cell_diagonal(&self) -> f32 {
        let [x, y] = self.cell();
        if x == y {
            x * std::f32::consts::SQRT_2
        } else {
            x.hypot(y)
        }
    }

    /// Rest (flat) position of particle (i, j) in the xy plane, m.
    pub fn rest_xy(&self, i: u32, j: u32) -> [f32; 2] {
        let [cx, cy] = self.cell();
        [-0.5 * self.size[0] + i as f32 * cx, -0.5 * self.size[1] + j as f32 * cy]
    }

    /// Rest position of particle `p`, m.
    pub fn rest_of(&self, p: u32) -> [f32; 2] {
        self.rest_xy(p % GRID_N, p / GRID_N)
    }

    /// World position of the bottom-left corner (particle (0, 0)) of the flat cloth, m.
    pub fn corner_xy(&self) -> [f32; 2] {
        self.rest_xy(0, 0)
    }

    /// The flat cloth, every particle at rest on the table (z = thickness).
    pub fn flat(&self) -> Vec<[f32; 4]> {
        (0..PARTICLES)
            .map(|p| {
                let [x, y] = self.rest_of(p);
                [x, y, self.thickness, 1.0]
            })
            .collect()
    }

    /// A point of the flat cloth (world xy, m) in flat-cloth coordinates: 0..1 across the cloth
    /// from the bottom-left corner, u along +x and v along +y (as the `uv` images hold them).
    pub fn cloth_uv(&self, xy: [f32; 2]) -> [f32; 2] {
        let [cx, cy] = self.corner_xy();
        [(xy[0] - cx) / self.size[0], (xy[1] - cy) / self.size[1]]
    }

    /// The flat-cloth point (rest xy, m) at flat-cloth coordinates `uv` ([`Self::cloth_uv`]'s
    /// inverse, for a cloth centred on the origin: the rest grid).
    pub fn rest_at_uv(&self, uv: [f32; 2]) -> [f32; 2] {
        [(uv[0] - 0.5) * self.size[0], (uv[1] - 0.5) * self.size[1]]
    }

    /// Checks the ranges the solver is built for.
    pub fn validate(&self) -> crate::Result<()> {
        let bad = |what: &str| Err(crate::Error::Config(what.to_string()));
        let finite = [
            self.size[0],
            self.size[1],
            self.areal_density,
            self.gravity,
            self.stretch_compliance,
            self.shear_compliance,
            self.bend_compliance,
            self.compression_compliance,
            self.settle_compression_compliance,
            self.damping,
            self.constraint_damping,
            self.thickness,
            self.roughness,
            self.self_distance,
            self.self_friction,
            self.table_static_friction,
            self.table_kinetic_friction,
            self.effector_static_friction,
            self.effector_kinetic_friction,
        ];
        if finite.iter().any(|v| !v.is_finite()) {
            return bad("material parameters must be finite numbers");
        }
        let [lo, hi] = SIDE_RANGE;
        if !self.size.iter().all(|s| (lo..=hi).contains(s)) {
            return bad(&format!(
                "material.size: {:?} m; each side must be within {}..{} cm",
                self.size,
                lo * 100.0,
                hi * 100.0
            ));
        }
        if !(0.001..=10.0).contains(&self.areal_density) {
            return bad("areal_density must be within 0.001..10 kg/m²");
        }
        if self.stretch_compliance < 0.0
            || self.shear_compliance < 0.0
            || self.bend_compliance < 0.0
            || self.compression_compliance < 0.0
            || self.settle_compression_compliance < 0.0
        {
            return bad("compliances must be ≥ 0 m/N");
        }
        if !(0.00005..=0.002).contains(&self.thickness) {
            return bad("thickness must be within 0.05..2 mm");
        }
        if self.self_distance > 0.003 || self.self_distance < 2.0 * self.thickness {
            return bad("self_distance must lie within 2·thickness..3 mm");
        }
        if self.damping < 0.0 || self.roughness < 0.0 || self.constraint_damping < 0.0 || self.self_friction < 0.0 {
            return bad("damping, constraint_damping, self_friction and roughness must be ≥ 0");
        }
        if self.table_kinetic_friction > self.table_static_friction
            || self.effector_kinetic_friction > self.effector_static_friction
            || self.table_kinetic_friction < 0.0
            || self.effector_kinetic_friction < 0.0
        {
            return bad("friction coefficients must satisfy 0 ≤ kinetic ≤ static");
        }
        Ok(())
    }
}

/// The constants above as WGSL source, prepended to every shader so no number is typed twice.
pub fn wgsl_constants() -> String {
    let mut s = String::new();
    let mut c = |name: &str, value: String| s.push_str(&format!("const {name} = {value};\n"));
    c("GRID_N", format!("{GRID_N}u"));
    c("PARTICLES", format!("{PARTICLES}u"));
    c("EFFECTOR_RADIUS", format!("{EFFECTOR_RADIUS:e}"));
    c("HASH_DIM", format!("{HASH_DIM}u"));
    c("HASH_CELLS", format!("{}u", HASH_DIM * HASH_DIM));
    c("HASH_CAPACITY", format!("{HASH_CAPACITY}u"));
    c("LAYER_LIST_CAPACITY", format!("{LAYER_LIST_CAPACITY}u"));
    c("LAYER_LIST_WORDS", format!("{LAYER_LIST_WORDS}u"));
    c("EDGES", format!("{EDGES}u"));
    s
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_refined_grid_at_one_vertex_a_cell_is_the_particle_grid() {
        assert_eq!(refined_triangles(1), triangles());
        let t = refined_triangles(3);
        assert_eq!(t.len(), 9 * triangles().len());
        assert_eq!(t.iter().flatten().max(), Some(&(76 * 76 - 1)));
    }

    use super::*;

    /// The paper's cloth keeps the hash cell and layer-list reach it always had, to the bit; a
    /// cloth of 5 mm cells gets wider cells, within which its layer tests reach.
    #[test]
    fn the_hash_cell_follows_the_layer_reach() {
        use crate::sim::model::{hash_cell, layer_reach};
        let sim = crate::sim::SimConfig::default();
        let p = crate::sim::scenario::Push::draw(&sim.scenario, &sim.material, 1, 0).instance_params(&sim);
        assert_eq!(
            (p.hash_cell.to_bits(), p.layer_list_reach_sq.to_bits()),
            (HASH_CELL.to_bits(), (0.00525f32 * 0.00525f32).to_bits())
        );
        let widest = SIDE_RANGE[1] / (GRID_N - 1) as f32;
        let h = hash_cell(layer_reach(widest));
        assert!(h > HASH_CELL && h >= 0.003f32.hypot(layer_reach(widest)) + 2.0 * GRID_DRIFT);
        assert!(HASH_DIM as f32 * h > SIDE_RANGE[1] && 2.0 * h < 3.0 * widest);
    }

    #[test]
    fn edge_count_is_that_of_the_passes() {
        assert_eq!(constraint_passes().iter().map(|p| p.edges.len() as u32).sum::<u32>(), EDGES);
    }

    #[test]
    fn grid_geometry() {
        assert!((CELL - 0.004).abs() < 1e-7);
        assert_eq!(triangles().len() as u32, TRIANGLES);
        let paper = Material::default();
        assert_eq!(paper.cell(), [CELL, CELL]);
        let [x, y] = paper.rest_xy(GRID_N - 1, GRID_N - 1);
        assert!((x - 0.05).abs() < 1e-6 && (y - 0.05).abs() < 1e-6);
        let wide = Material { size: [0.12, 0.07], ..Material::default() };
        let [x, y] = wide.rest_xy(GRID_N - 1, GRID_N - 1);
        assert!(
            (x - 0.06).abs() < 1e-6
                && (y - 0.035).abs() < 1e-6
                && wide.corner_xy().iter().zip([x, y]).all(|(c, h)| (c + h).abs() < 1e-6)
        );
        assert!(wide.cloth_uv([x, y]).iter().all(|u| (u - 1.0).abs() < 1e-6));
        // Every triangle is counter-clockwise seen from +z.
        for m in [paper, wide] {
            for t in triangles() {
                let p: Vec<[f32; 2]> = t.iter().map(|&k| m.rest_of(k)).collect();
                let cross = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[1][1] - p[0][1]) * (p[2][0] - p[0][0]);
                assert!(cross > 0.0);
            }
        }
    }

    #[test]
    fn constraint_passes_are_conflict_free_and_cover_every_edge_once() {
        let passes = constraint_passes();
        assert_eq!(passes.len(), 12);
        let mut all = std::collections::HashSet::new();
        let paper = Material::default();
        let wide = Material { size: [0.12, 0.07], ..Material::default() };
        let sim = crate::sim::SimConfig::default();
        let params =
            |m: &Material| crate::sim::scenario::Push::draw(&sim.scenario, m, 1, 0).instance_params_with(&sim, m);
        let (pp, pw) = (params(&paper), params(&wide));
        let rest_length =
            |prm, kind, along_y| crate::sim::cpu::pass_rest(prm, &ConstraintPass { kind, along_y, edges: Vec::new() });
        for pass in &passes {
            let mut seen = std::collections::HashSet::new();
            for &[a, b] in &pass.edges {
                assert!(seen.insert(a) && seen.insert(b), "particle shared within a pass");
                for (m, prm) in [(&paper, &pp), (&wide, &pw)] {
                    let ([ax, ay], [bx, by]) = (m.rest_of(a), m.rest_of(b));
                    let d = (ax - bx).hypot(ay - by);
                    assert!((d - rest_length(prm, pass.kind, pass.along_y)).abs() < 1e-6, "{:?} {d}", m.size);
                }
                assert!(all.insert((a.min(b), a.max(b))), "edge twice");
            }
        }
        // The paper's rest lengths are the values they always had, to the bit.
        assert_eq!(
            [rest_length(&pp, 0, true), rest_length(&pp, 1, false), rest_length(&pp, 2, false)],
            [CELL, CELL * std::f32::consts::SQRT_2, 2.0 * CELL]
        );
        // 12 constraints per interior particle, each shared by two particles.
        let expected = 2 * 25 * 26 + 2 * 25 * 25 + 2 * 24 * 26;
        assert_eq!(all.len(), expected);
    }

    #[test]
    fn hash_grid_covers_the_cloth_and_a_layer_test() {
        assert!(HASH_DIM as f32 * HASH_CELL > SIZE);
        assert!(HASH_CELL >= (0.003f32 * 0.003 + 0.003 * 0.003).sqrt() + 2.0 * GRID_DRIFT);
        // Three cells never span the paper's flat cloth particle and the one three grid steps away.
        const { assert!(2.0 * HASH_CELL < 3.0 * CELL) };
        // On any flat cloth, the particles within a layer list's reach are grid neighbours that
        // never self-collide: its lists stay empty.
        let smallest_cell = SIDE_RANGE[0] / (GRID_N - 1) as f32;
        assert!((crate::sim::model::SELF_EXCLUDE + 1) as f32 * smallest_cell > HASH_CELL);
    }

    #[test]
    fn default_material_is_valid_and_bad_ones_are_refused() {
        Material::default().validate().unwrap();
        let m = Material { thickness: -1.0, ..Material::default() };
        assert!(m.validate().is_err());
        let m = Material { gravity: f32::NAN, ..Material::default() };
        assert!(m.validate().is_err());
        for size in [[0.05, 0.1], [0.13, 0.1], [-0.1, 0.1], [0.12, 0.0599]] {
            let e = Material { size, ..Material::default() }.validate().unwrap_err().to_string();
            assert!(e.contains("size"), "{size:?}: {e}");
        }
        Material { size: [0.07, 0.125], ..Material::default() }.validate().unwrap();
    }

    #[test]
    fn texture_is_spread_over_unit_interval() {
        let v: Vec<f32> = (0..PARTICLES).map(texture01).collect();
        assert!(v.iter().all(|x| (0.0..1.0).contains(x)));
        let mean = v.iter().sum::<f32>() / v.len() as f32;
        assert!((mean - 0.5).abs() < 0.05, "mean {mean}");
    }
}
