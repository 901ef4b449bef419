//! Steps 4–7 of a substep on the CPU: the effector tether, layer separation (with the hash cells
//! and layer lists it reads), table and effector contact.

use super::{effector_at, rest_height, settling, v3};
use crate::cloth::{self, EFFECTOR_RADIUS, GRID_N, HASH_CAPACITY, HASH_DIM, PARTICLES};
use crate::sim::layout::InstanceParams;
use crate::sim::model::*;
use crate::sim::scenario::{settle_step, step_dt, step_time};
use glam::{Vec2, Vec3};

/// Barycentric coordinates of the point of triangle (a, b, c) closest to `p` (Ericson, RTCD 5.1.5).
#[inline]
pub fn closest_barycentric(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return Vec3::new(1.0, 0.0, 0.0);
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return Vec3::new(0.0, 1.0, 0.0);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return Vec3::new(1.0 - v, v, 0.0);
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return Vec3::new(0.0, 0.0, 1.0);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return Vec3::new(1.0 - w, 0.0, w);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return Vec3::new(0.0, 1.0 - w, w);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    Vec3::new(1.0 - v - w, v, w)
}

/// Unit normal of the cloth at particle (i, j) from its row and column neighbours (one-sided at
/// the border), or `None` where the cloth is folded flat onto itself there.
#[inline]
pub fn surface_normal(q: impl Fn(u32) -> Vec3, i: i32, j: i32) -> Option<Vec3> {
    let n = GRID_N as i32;
    let at = |a: i32, b: i32| q((b.clamp(0, n - 1) * n + a.clamp(0, n - 1)) as u32);
    let u = at(i + 1, j) - at(i - 1, j);
    let v = at(i, j + 1) - at(i, j - 1);
    let c = u.cross(v);
    let l = c.length();
    (l > 1e-12).then(|| c / l)
}

/// How far particle `q` (start of substep `x`) intrudes into the layer of width `self_distance`
/// around particle `qo` (`xo`), measured along the normal `nrm`, and from which side (0: +normal,
/// 1: −normal). The side is the one the particle was on at the start of the substep, so a layer
/// cannot be pushed through. Only particles within the cloth's `layer_reach` sideways count: every point of
/// a layer has one of its particles that close, so layers keep an even distance instead of resting
/// on particle-sized bumps.
#[inline]
pub fn layer_intrusion(prm: &InstanceParams, nrm: Vec3, q: Vec3, x: Vec3, qo: Vec3, xo: Vec3) -> Option<(usize, f32)> {
    let d = q - qo;
    let h = d.dot(nrm);
    if (d - nrm * h).length() >= prm.layer_reach {
        return None;
    }
    let h0 = (x - xo).dot(nrm);
    let above = if h0 != 0.0 { h0 > 0.0 } else { h >= 0.0 };
    let depth = if above { prm.self_distance - h } else { prm.self_distance + h };
    (depth > 0.0).then_some((if above { 0 } else { 1 }, depth))
}

/// Long-range attachment to the pressed point (Kim et al. 2012): while the effector pushes (and
/// holds at the end), no
/// particle may be farther from the grip than it is from the gripped material point in the flat cloth (plus
/// [`TETHER_SLACK`]). A pinched cloth is inextensible, but one Gauss–Seidel sweep per substep
/// passes the pull on only a few cells a substep, and the cloth behind the effector would stretch. Returns the correction
/// for a particle (index `p`) currently at `q`.
#[inline]
pub fn tether(prm: &InstanceParams, p: u32, q: Vec3, anchor: Option<Vec3>) -> Vec3 {
    let Some(anchor) = anchor else { return Vec3::ZERO };
    let reach = tether_reach(prm, p);
    let d = q - anchor;
    let l = d.length();
    if l <= reach {
        return Vec3::ZERO;
    }
    d * ((reach - l) / l)
}

/// Where the [`tether`] pulls to at time `t` (s), or `None` when it is off: the grip, raised with
/// it (c.z is press_z exactly while a press drags), while the effector pushes and holds.
#[inline]
pub fn tether_anchor(prm: &InstanceParams, t: f32) -> Option<Vec3> {
    let t1 = prm.t_descend;
    if t <= t1 || t > t1 + prm.t_push + prm.t_dwell {
        return None;
    }
    let (c, _) = effector_at(prm, t);
    Some(Vec3::new(c.x, c.y, prm.thickness + (c.z - prm.press_z)))
}

/// How far particle `p` may be from the [`tether_anchor`]: its distance from the gripped material
/// point in the flat cloth plus [`TETHER_SLACK`], m.
#[inline]
pub fn tether_reach(prm: &InstanceParams, p: u32) -> f32 {
    let [rx, ry] = super::rest_xy(prm, p);
    Vec2::new(rx - prm.grip_x, ry - prm.grip_y).length() + TETHER_SLACK
}

/// Wrapped self-collision hash cell of a position in a grid of `side`-wide cells (as the GPU grid
/// computes it; `InstanceParams::hash_cell`).
#[inline]
pub fn hash_cell(x: Vec3, side: f32) -> (i32, i32) {
    let (cx, cy) = (floor_i32(x.x / side), floor_i32(x.y / side));
    (cx.rem_euclid(HASH_DIM as i32), cy.rem_euclid(HASH_DIM as i32))
}

/// `v.floor() as i32` for every `v` (NaN and out-of-range included), without the call to libm's
/// `floorf` that baseline x86-64 makes for `floor` (it has no rounding instruction before SSE4.1).
#[inline]
fn floor_i32(v: f32) -> i32 {
    let t = v as i32;
    if t as f32 > v {
        t.saturating_sub(1)
    } else {
        t
    }
}

fn cells_adjacent(a: (i32, i32), b: (i32, i32)) -> bool {
    let near = |u: i32, v: i32| {
        let d = (u - v).rem_euclid(HASH_DIM as i32);
        d <= 1 || d == HASH_DIM as i32 - 1
    };
    near(a.0, b.0) && near(a.1, b.1)
}

/// The particles whose layers particle `p` tests until the next grid rebuild
/// (layers.wgsl's `gather_build`), before the capacity cut of [`layer_lists`]: those in the
/// 3×3 hash cells around its own (`cells`, each particle's at the rebuild) that are not within
/// SELF_EXCLUDE grid steps and lie less than one hash cell from it sideways at the start of the
/// rebuilding substep (`x`). In index order: the GPU's order is its atomics', which the gather's
/// max makes irrelevant; a list that overflows keeps its lowest indices on both sides.
pub fn layer_candidates(prm: &InstanceParams, x: &[[f32; 4]], cells: &[(i32, i32)], p: u32) -> Vec<u16> {
    let (i, j) = ((p % GRID_N) as i32, (p / GRID_N) as i32);
    let xi = x[p as usize];
    let mut list = Vec::new();
    for o in 0..PARTICLES {
        let (oi, oj) = ((o % GRID_N) as i32, (o / GRID_N) as i32);
        if (oi - i).abs() <= SELF_EXCLUDE && (oj - j).abs() <= SELF_EXCLUDE {
            continue;
        }
        if !cells_adjacent(cells[p as usize], cells[o as usize]) {
            continue;
        }
        let (dx, dy) = (xi[0] - x[o as usize][0], xi[1] - x[o as usize][1]);
        if dx * dx + dy * dy < prm.layer_list_reach_sq {
            list.push(o as u16);
        }
    }
    list
}

/// Each hash cell's nine wrapped cells (itself and its neighbours; distinct, as HASH_DIM ≥ 3), by
/// cell index `y × HASH_DIM + x`.
fn nine_cells() -> &'static [[usize; 9]] {
    static NINE: std::sync::OnceLock<Vec<[usize; 9]>> = std::sync::OnceLock::new();
    NINE.get_or_init(|| {
        let dim = HASH_DIM as i32;
        (0..dim * dim)
            .map(|c| {
                let (cx, cy) = (c % dim, c / dim);
                let mut n = [0; 9];
                for (k, (ox, oy)) in (-1..=1).flat_map(|oy| (-1..=1).map(move |ox| (ox, oy))).enumerate() {
                    n[k] = ((cy + oy).rem_euclid(dim) * dim + (cx + ox).rem_euclid(dim)) as usize;
                }
                n
            })
            .collect()
    })
}

/// Every particle's layer list for one instance `prm` at a grid rebuild (its positions `x`): its
/// [`layer_candidates`], at most LAYER_LIST_CAPACITY of them; and whether any had more, or a hash
/// cell held more than HASH_CAPACITY particles. Found
/// through the hash cells, as the GPU does, rather than by testing every pair: the same lists, in
/// the same (index) order, at a fraction of the cost (`layer_lists_equal_the_pairwise_filter`).
pub fn layer_lists(prm: &InstanceParams, x: &[[f32; 4]]) -> (Vec<Vec<u16>>, bool) {
    let mut lists = vec![Vec::new(); x.len()];
    let overflow = layer_lists_into(prm, x, &mut lists);
    (lists, overflow)
}

/// The particles as the candidate scan reads them: sideways position, index and grid place,
/// stored cell by cell (the scan reads memory in order and divides nothing), one array per field
/// and padded by a chunk, so that [`scan_run`] tests SCAN_CHUNK slots at once (the same values and
/// tests as reading `x` by index).
struct Slots {
    x: Vec<f32>,
    y: Vec<f32>,
    i: Vec<i32>,
    j: Vec<i32>,
    o: Vec<u16>,
}

const SCAN_CHUNK: usize = 8;

/// Appends to `found` (from `n` on) the slots `a..b` that are layer candidates of the particle at
/// grid place `(i, j)` and sideways position `(x, y)`; returns the new length. Each chunk's tests
/// are branch-free (the compiler makes them vector operations); only its passing slots are walked.
#[inline(always)]
fn scan_run(
    s: &Slots,
    [a, b]: [usize; 2],
    (i, j): (i32, i32),
    (x, y): (f32, f32),
    reach_sq: f32,
    found: &mut [u16],
    mut n: usize,
) -> usize {
    let mut k = a;
    while k < b {
        let chunk = k..k + SCAN_CHUNK;
        let (sx, sy): (&[f32; SCAN_CHUNK], &[f32; SCAN_CHUNK]) =
            (s.x[chunk.clone()].try_into().unwrap(), s.y[chunk.clone()].try_into().unwrap());
        let (si, sj): (&[i32; SCAN_CHUNK], &[i32; SCAN_CHUNK]) =
            (s.i[chunk.clone()].try_into().unwrap(), s.j[chunk].try_into().unwrap());
        let mut pass = [0u32; SCAN_CHUNK];
        for l in 0..SCAN_CHUNK {
            let own = ((si[l] - i).abs() <= SELF_EXCLUDE) & ((sj[l] - j).abs() <= SELF_EXCLUDE);
            let (dx, dy) = (x - sx[l], y - sy[l]);
            pass[l] = (!own & (dx * dx + dy * dy < reach_sq) & (k + l < b)) as u32;
        }
        let mut bits = pass.iter().enumerate().fold(0u32, |bits, (l, &m)| bits | m << l);
        while bits != 0 {
            found[n] = s.o[k + bits.trailing_zeros() as usize];
            n += 1;
            bits &= bits - 1;
        }
        k += SCAN_CHUNK;
    }
    n
}

/// [`layer_lists`] into `lists` (one per particle; their allocations are reused), returning
/// whether one overflowed.
pub fn layer_lists_into(prm: &InstanceParams, x: &[[f32; 4]], lists: &mut [Vec<u16>]) -> bool {
    layer_lists_isa(super::Isa::Detect, prm, x, lists)
}

// Built for AVX2 where the CPU has it: the scan's chunks are one vector each.
dispatch!(
    layer_lists_isa,
    layer_lists_avx2,
    layer_lists_portable,
    (prm: &InstanceParams, x: &[[f32; 4]], lists: &mut [Vec<u16>]) -> bool
);

/// [`layer_lists_into`] for the target's baseline instructions (inlined into the AVX2 build).
#[inline(always)]
fn layer_lists_portable(prm: &InstanceParams, x: &[[f32; 4]], lists: &mut [Vec<u16>]) -> bool {
    let dim = HASH_DIM as usize;
    let cells: Vec<usize> = x
        .iter()
        .map(|&p| {
            let (cx, cy) = hash_cell(v3(p), prm.hash_cell);
            cy as usize * dim + cx as usize
        })
        .collect();
    // The particles of each cell, in index order: cell c holds slots start[c]..start[c + 1].
    let mut start = vec![0usize; dim * dim + 1];
    for &c in &cells {
        start[c + 1] += 1;
    }
    for k in 1..start.len() {
        start[k] += start[k - 1];
    }
    let mut fill = start.clone();
    let padded = cells.len() + SCAN_CHUNK;
    let mut slots = Slots {
        x: vec![0.0; padded],
        y: vec![0.0; padded],
        i: vec![0; padded],
        j: vec![0; padded],
        o: vec![0; padded],
    };
    // Per cell, the smallest and largest grid column and row of its particles: a particle whose
    // nine cells hold only particles within SELF_EXCLUDE of it has no candidates (the GPU's `mark`
    // skips it the same way, through its grid spans).
    let mut span = vec![[i32::MAX, i32::MIN, i32::MAX, i32::MIN]; dim * dim];
    for (o, &c) in cells.iter().enumerate() {
        let (oi, oj) = ((o as u32 % GRID_N) as i32, (o as u32 / GRID_N) as i32);
        let f = fill[c];
        (slots.x[f], slots.y[f], slots.i[f], slots.j[f], slots.o[f]) = (x[o][0], x[o][1], oi, oj, o as u16);
        fill[c] += 1;
        let s = &mut span[c];
        *s = [s[0].min(oi), s[1].max(oi), s[2].min(oj), s[3].max(oj)];
    }
    // The union of the spans of each cell's nine, for the cells that hold a particle.
    let nine = nine_cells();
    let mut reach = vec![None::<[i32; 4]>; dim * dim];
    let mut reach_of = |c: usize| {
        *reach[c].get_or_insert_with(|| {
            nine[c].iter().map(|&c| span[c]).fold([i32::MAX, i32::MIN, i32::MAX, i32::MIN], |a, s| {
                [a[0].min(s[0]), a[1].max(s[1]), a[2].min(s[2]), a[3].max(s[3])]
            })
        })
    };
    // A cell with more particles than the GPU's grid has slots: the GPU flags the cloth (grid
    // `insert`) and scans the whole cloth for the candidates the cell could not hold, so both keep
    // the same ones; the reference flags it too.
    let mut overflow = start.windows(2).any(|w| w[1] - w[0] > HASH_CAPACITY as usize);
    // The nine cells hold each particle at most once, so `found` has room.
    let mut found = vec![0u16; cells.len()];
    for (p, list) in (0..PARTICLES).zip(lists.iter_mut()) {
        list.clear();
        let (i, j) = ((p % GRID_N) as i32, (p / GRID_N) as i32);
        let c = cells[p as usize];
        let xi = x[p as usize];
        let [i0, i1, j0, j1] = reach_of(c);
        if (i0 - i).abs().max((i1 - i).abs()) <= SELF_EXCLUDE && (j0 - j).abs().max((j1 - j).abs()) <= SELF_EXCLUDE {
            continue;
        }
        // The nine cells as runs of consecutive cells (a row of three, unless it wraps), whose
        // slots are consecutive too.
        let (mut n, mut k) = (0, 0);
        while k < 9 {
            let first = nine[c][k];
            while k + 1 < 9 && nine[c][k + 1] == nine[c][k] + 1 {
                k += 1;
            }
            let run = [start[first], start[nine[c][k] + 1]];
            n = scan_run(&slots, run, (i, j), (xi[0], xi[1]), prm.layer_list_reach_sq, &mut found, n);
            k += 1;
        }
        list.extend_from_slice(&found[..n]);
        list.sort_unstable();
        overflow |= list.len() > cloth::LAYER_LIST_CAPACITY as usize;
        list.truncate(cloth::LAYER_LIST_CAPACITY as usize);
    }
    overflow
}

/// Step 5's gather for one particle (what the GPU's layer gather writes to `layer_out`): its
/// surface normal from the positions after the constraint passes `q`, and how far to move along it
/// (the deepest intrusion from the +normal side less the deepest from the −normal side) against
/// `candidates`. `None` on a substep without layers (`collide` false), without candidates, or
/// where the normal is undefined: the normal serves only this pass and its friction.
#[inline]
pub fn layer_separation(
    prm: &InstanceParams,
    x: &[[f32; 4]],
    q: &[[f32; 4]],
    candidates: &[u16],
    p: u32,
    collide: bool,
) -> Option<(Vec3, f32)> {
    // Nothing to separate from: skipped, as the GPU skips the particles it does not queue (its
    // `collide` then adds nothing either).
    if candidates.is_empty() {
        return None;
    }
    let qv = |k: u32| v3(q[k as usize]);
    let (i, j) = ((p % GRID_N) as i32, (p / GRID_N) as i32);
    let nrm = if collide { surface_normal(qv, i, j) } else { None }?;
    let (qi, xi) = (qv(p), v3(x[p as usize]));
    let mut lift = [0.0f32; 2];
    for &o in candidates {
        let o = o as u32;
        if let Some((side, depth)) = layer_intrusion(prm, nrm, qi, xi, qv(o), v3(x[o as usize])) {
            lift[side] = lift[side].max(depth);
        }
    }
    Some((nrm, lift[0] - lift[1]))
}

/// Which substep [`collide_particle`] finishes: `step` substeps are done, of length `dt`; whether
/// the effector and layers collide in it. [`Substep::clock`] works out once per cloth what every
/// particle's step 4–7 reads of the clock and the effector.
#[derive(Clone, Copy, Debug)]
pub struct Substep {
    pub step: u32,
    pub dt: f32,
    pub collide: bool,
}

/// A substep's clock for one cloth: the same values, from the same operations, as each
/// particle used to compute for itself (`settle_step` alone is a loop).
#[derive(Clone, Copy, Debug)]
pub struct Clock {
    pub collide: bool,
    /// Length of the substep, s, and whether the effector has lifted clear.
    pub h: f32,
    pub settling: bool,
    /// Where the tether pulls to during the substep ([`tether_anchor`] at its end).
    pub anchor: Option<Vec3>,
    /// Effector centre at the start and the end of the substep, and whether it is still in play.
    pub c0: Vec3,
    pub c1: Vec3,
    pub active: bool,
}

impl Substep {
    pub fn clock(self, prm: &InstanceParams) -> Clock {
        let Substep { step, dt, collide } = self;
        let s0 = settle_step(prm, dt);
        let t_end = step_time(prm, s0, step + 1, dt);
        let (c0, _) = effector_at(prm, step_time(prm, s0, step, dt));
        let (c1, active) = effector_at(prm, t_end);
        let (h, settling) = (step_dt(prm, s0, step, dt), settling(prm, step, dt));
        Clock { collide, h, settling, anchor: tether_anchor(prm, t_end), c0, c1, active }
    }
}

/// Steps 4–7: everything after the constraint passes, for one particle: the effector tether, layer
/// separation, table and effector contact, velocity. `x` holds the instance's positions at the
/// start of the substep, `q` its positions after the constraint passes, `candidates` the
/// particles whose layers it tests (its list from [`layer_lists`] at the latest grid rebuild); `step`
/// substeps are done.
#[inline]
pub fn collide_particle(
    prm: &InstanceParams,
    x: &[[f32; 4]],
    q: &[[f32; 4]],
    candidates: &[u16],
    p: u32,
    clock: &Clock,
) -> ([f32; 4], [f32; 4]) {
    let &Clock { collide, h, settling, anchor, c0, c1, active } = clock;
    let qv = |k: u32| v3(q[k as usize]);
    let xi = v3(x[p as usize]);
    let qi = qv(p);
    let (i, j) = ((p % GRID_N) as i32, (p / GRID_N) as i32);
    let n = GRID_N as i32;
    let mut dx = Vec3::ZERO;

    // 4. Tether to the effector's grip while it pushes.
    dx += tether(prm, p, qi + dx, anchor);

    // 5. Layers: keep other layers of the cloth `self_distance` away along this particle's normal.
    let (nrm, separation) = match layer_separation(prm, x, q, candidates, p, collide) {
        Some((nrm, separation)) => (Some(nrm), separation),
        None => (None, 0.0),
    };
    if let Some(nrm) = nrm {
        let relaxation = if settling { prm.settle_relaxation } else { prm.relaxation };
        dx += nrm * (relaxation * separation);
    }

    let mut pn = qi + dx;

    // 6. Table.
    let r = rest_height(prm, p);
    if pn.z < r {
        let depth = r - pn.z;
        pn.z = r;
        let slip = Vec2::new(pn.x - xi.x, pn.y - xi.y);
        let sl = slip.length();
        if sl < prm.table_mu_s * depth {
            pn.x = xi.x;
            pn.y = xi.y;
        } else if sl > 0.0 {
            let k = (prm.table_mu_k * depth / sl).min(1.0);
            pn.x -= slip.x * k;
            pn.y -= slip.y * k;
        }
    }

    // 7. Effector, against the (up to six) triangles that contain this particle.
    // The particles the GPU's `collide` queues for its `effector` kernel.
    let near_effector = active && (qi - c1).length() < prm.effector_reach;
    if near_effector {
        let mut push = Vec3::ZERO;
        let mut count = 0u32;
        let mut grip = 0.0f32;
        for cj in (j - 1)..=j {
            for ci in (i - 1)..=i {
                if ci < 0 || cj < 0 || ci >= n - 1 || cj >= n - 1 {
                    continue;
                }
                let a = (cj * n + ci) as u32;
                let b = a + 1;
                let c = a + GRID_N + 1;
                let d = a + GRID_N;
                for tri in [[a, b, c], [a, c, d]] {
                    let Some(slot) = tri.iter().position(|&t| t == p) else { continue };
                    let (pa, pb, pc) = (qv(tri[0]), qv(tri[1]), qv(tri[2]));
                    let bary = closest_barycentric(c1, pa, pb, pc);
                    let near = pa * bary.x + pb * bary.y + pc * bary.z;
                    let diff = near - c1;
                    let dist = diff.length();
                    // Touching: within the effector's radius plus the cloth's half thickness. Pushed
                    // aside only past the squeezed thickness, so a pressed cloth is not squirted out
                    // sideways; the squeeze is what the friction grips with.
                    let touch = EFFECTOR_RADIUS + prm.thickness - dist;
                    if touch > 0.0 && dist > 1e-9 {
                        grip = grip.max(touch);
                        count += 1;
                        let pen = touch - prm.press_depth;
                        if pen > 0.0 {
                            push += diff * (pen * bary[slot] / (dist * bary.dot(bary)));
                        }
                    }
                }
            }
        }
        if count > 0 {
            pn += push / count as f32;
            // Friction in the table's plane (the effector presses the cloth onto the table), with
            // the contact's depth as its budget: every vertex of a pressed triangle is held.
            let mut rel = (pn - xi) - (c1 - c0);
            rel.z = 0.0;
            let rl = rel.length();
            if rl < prm.effector_mu_s * grip {
                pn -= rel;
            } else if rl > 0.0 {
                pn -= rel * (prm.effector_mu_k * grip / rl).min(1.0);
            }
        }
    }

    // A layer contact: a normal and something to separate (friction and, while settling, the
    // inelastic velocity below act only there).
    let contact = nrm.filter(|_| separation != 0.0);
    // Friction against the layer this particle rests on (taken as still), as on the table.
    if let Some(nrm) = contact {
        let mut slip = pn - xi;
        slip -= nrm * slip.dot(nrm);
        let sl = slip.length();
        let budget = prm.self_friction * prm.relaxation * separation.abs();
        if sl < budget {
            pn -= slip;
        } else if sl > 0.0 {
            pn -= slip * (budget / sl);
        }
    }

    // Near the effector: never deeper in the sphere than the pressed particle under it, whatever
    // the triangles and the layers did (where a crumple wraps the sphere the triangles' pushes
    // cancel, and layer friction holds the particle where it was).
    if near_effector {
        let out = pn - c1;
        let ol = out.length();
        let floor_dist = EFFECTOR_RADIUS + prm.thickness - prm.press_depth;
        if ol < floor_dist && ol > 1e-9 {
            pn += out * ((floor_dist - ol) / ol);
        }
    }

    // Never below the table (the effector may have pressed it there).
    pn.z = pn.z.max(r);
    let mut vn = (pn - xi) / h;
    // While settling a layer contact is inelastic: the velocity along its normal goes, so a layer
    // that was pushed apart does not bounce back through its neighbour (fewer crossings at rest;
    // during the push it would hold the layers together and cross more: docs/experiments.md).
    if let (Some(nrm), true) = (contact, settling) {
        vn -= nrm * vn.dot(nrm);
    }
    ([pn.x, pn.y, pn.z, 1.0], [vn.x, vn.y, vn.z, 0.0])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lists found through the hash cells are the pairwise filter's, cut to capacity, on a
    /// cloth crumpled so that layers lie over each other (and across the grid's wrap): the paper's,
    /// and a 12.5 × 9 cm one whose wider hash cells reach its 5 mm cells' layers.
    #[test]
    fn floor_i32_is_floor_then_cast() {
        let mut values = vec![f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 0.0, -0.0, 3e9, -3e9, 2147483520.0];
        values.extend((-400..400).map(|k| k as f32 * 0.137));
        values.extend((-20..20).map(|k| k as f32));
        values.extend([-1e-30, 1e-30, -0.5, 0.5, -1.0 + f32::EPSILON, 8388607.5, -8388607.5]);
        for v in values {
            assert_eq!(floor_i32(v), v.floor() as i32, "{v:e}");
        }
    }

    /// While settling, a layer contact takes the velocity along its normal and nothing else: on a
    /// fold whose top layer moves down into the one under it, every particle in contact ends with
    /// the pushing substep's velocity less its normal component, the others with the same one.
    #[test]
    fn layer_contacts_are_inelastic_while_settling() {
        let sim = crate::sim::SimConfig::default();
        let m = cloth::Material::default();
        let mut prm = crate::sim::scenario::Push::draw(&sim.scenario, &m, 1, 0).instance_params_with(&sim, &m);
        // The same relaxation either way, so that only the velocity may differ.
        prm.settle_relaxation = prm.relaxation;
        let mut x = m.flat();
        for (p, xp) in x.iter_mut().enumerate() {
            let (i, j) = (p as u32 % GRID_N, p as u32 / GRID_N);
            if i < GRID_N / 3 {
                let [a, b] = m.rest_xy(2 * (GRID_N / 3) - i, j);
                *xp = [a + 0.0003 * (j % 2) as f32, b, 0.0025, 1.0];
            }
        }
        // The top layer moves down and sideways during the substep.
        let q: Vec<[f32; 4]> = x
            .iter()
            .map(|&[a, b, z, w]| if z > 0.002 { [a + 0.0001, b, z - 0.0008, w] } else { [a, b, z, w] })
            .collect();
        let (lists, _) = layer_lists(&prm, &x);
        let far = Vec3::new(1.0, 1.0, 1.0);
        let clock =
            |settling| Clock { collide: true, h: 1e-3, settling, anchor: None, c0: far, c1: far, active: false };
        let mut contacts = 0;
        for p in 0..PARTICLES {
            let pushing = collide_particle(&prm, &x, &q, &lists[p as usize], p, &clock(false));
            let settling = collide_particle(&prm, &x, &q, &lists[p as usize], p, &clock(true));
            assert_eq!(pushing.0, settling.0, "particle {p}: the position does not depend on it");
            let (v0, v1) = (v3(pushing.1), v3(settling.1));
            match layer_separation(&prm, &x, &q, &lists[p as usize], p, true) {
                Some((nrm, separation)) if separation != 0.0 => {
                    // Those that had a normal part to lose (the layer under a fold rests on the table).
                    contacts += (v0.dot(nrm).abs() > 1e-3) as usize;
                    assert!(v1.dot(nrm).abs() <= 1e-5 * v0.length(), "particle {p}: {v1} along {nrm}");
                    assert!((v1 - (v0 - nrm * v0.dot(nrm))).length() < 1e-6 * v0.length(), "particle {p}");
                }
                _ => assert_eq!(pushing.1, settling.1, "particle {p}: no layer contact"),
            }
        }
        assert!(contacts > 50, "{contacts} particles in layer contact moving along its normal");
    }

    #[test]
    fn layer_lists_equal_the_pairwise_filter() {
        let sim = crate::sim::SimConfig::default();
        for size in [[cloth::SIZE; 2], [0.125, 0.09]] {
            let m = cloth::Material { size, ..Default::default() };
            let prm = crate::sim::scenario::Push::draw(&sim.scenario, &m, 1, 0).instance_params_with(&sim, &m);
            let mut x = m.flat();
            // Fold the left third of the cloth over the middle, and scatter a few particles.
            for (p, xp) in x.iter_mut().enumerate() {
                let (i, j) = (p as u32 % GRID_N, p as u32 / GRID_N);
                if i < GRID_N / 3 {
                    let [a, b] = m.rest_xy(2 * (GRID_N / 3) - i, j);
                    *xp = [a + 0.0007 * (j % 3) as f32, b, 0.0025, 1.0];
                }
            }
            let cells: Vec<(i32, i32)> = x.iter().map(|&p| hash_cell(v3(p), prm.hash_cell)).collect();
            let (lists, _) = layer_lists(&prm, &x);
            // The build for the baseline instructions finds the same (the CPU's may be AVX2's).
            let mut portable = vec![Vec::new(); x.len()];
            layer_lists_portable(&prm, &x, &mut portable);
            assert_eq!(portable, lists, "{size:?}: the portable build");
            let mut layered = 0;
            for p in 0..PARTICLES {
                let mut want = layer_candidates(&prm, &x, &cells, p);
                want.truncate(cloth::LAYER_LIST_CAPACITY as usize);
                layered += !want.is_empty() as usize;
                assert_eq!(lists[p as usize], want, "{size:?}: particle {p}");
            }
            assert!(layered > 100, "{size:?}: {layered} particles with candidates");
        }
    }
}
