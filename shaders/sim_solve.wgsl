// One XPBD substep, mirroring src/sim/cpu.rs: `step_motion` (each cloth's effector and clock, once
// per cloth), `constraints` or `constraints_per_cloth` (1–2: predict and the conflict-free
// constraint passes, one workgroup or one invocation per cloth), `collide` (4–6 and the end of 7:
// a per-particle gather, no float atomics; it queues the particles near the effector) and
// `effector` (7 for those), with the layer gather between constraints and collide
// (sim_layers.wgsl). Also here: `edge_slack` (once per run_chunk, before the first substep) and
// `relax` (the stretch relaxation of cloths that are done).
// On a CPU adapter (lavapipe) a big kernel is slow for every invocation, even where its heavy
// branch is not taken (measured: `collide` with the effector's triangle tests inline took 31 ms a
// substep at 1000 cloths, 17 ms without them, though they run for ~20 particles of 676): work
// that only some particles need gets its own queue and dispatch, and what is the same for a whole
// cloth is computed once per cloth.

@group(0) @binding(0) var<uniform> step_u: StepUniform;
@group(0) @binding(1) var<uniform> solve_u: SolveUniform;
@group(0) @binding(2) var<storage, read> params: array<InstanceParams>;
@group(0) @binding(3) var<storage, read> state: array<InstanceState>;
@group(0) @binding(4) var<storage, read> pos_in: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> vel: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> pred: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> pos_out: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read> edges: array<vec2<u32>>;
// The constraint passes, in solve order.
@group(0) @binding(9) var<storage, read> passes: array<PassUniform>;
// The cloths still running, packed (sim_grid.wgsl).
@group(0) @binding(10) var<storage, read> running: array<u32>;
// Positions at the start of the motion: compression is resisted only below the lengths they give
// (`edge_slack`).
@group(0) @binding(11) var<storage, read> start_pos: array<vec4<f32>>;
// The layer gather's result per particle (sim_layers.wgsl).
@group(0) @binding(12) var<storage, read> layer_out: array<vec4<f32>>;
// Each cloth's effector and clock for this substep (`step_motion`).
@group(0) @binding(13) var<storage, read_write> motion: array<StepMotion>;
// The particles near the effector, queued by `collide` for `effector` in the second half
// (`effector_queue`; the first is the layer gather's), their count in [2] and the dispatched
// length in [3] (sim_layers.wgsl's `schedule_effector` sizes the dispatch).
@group(0) @binding(14) var<storage, read_write> queue: array<u32>;
@group(0) @binding(15) var<storage, read_write> queue_info: array<atomic<u32>>;
// Per cloth and edge (`edges` order), the length below which a stretch or shear edge resists
// compression: its length at the start of the motion, or its rest length if shorter (`edge_slack`).
@group(0) @binding(16) var<storage, read_write> slack: array<f32>;

// 1–2. One workgroup per cloth: predict into workgroup memory, project every constraint pass there
// (a barrier between passes), write the result to `pred`. One dispatch instead of thirteen.
const CONSTRAINT_THREADS: u32 = 64u;
var<workgroup> q: array<vec3<f32>, PARTICLES>;
var<workgroup> skip: u32;

// Projects edge e of pass `info` (a conflict-free pass: its edges share no particle).
fn project_edge(prm: PassParams, info: PassUniform, e: u32, base: u32, inst: u32) {
    let edge = edges[info.offset + e];
    let pa = q[edge.x];
    let pb = q[edge.y];
    var corr: vec3<f32>;
    if info.kind == BEND {
        corr = bend_correction(prm, pa, pb, base + edge.x, base + edge.y);
    } else {
        corr = edge_correction(prm, info.kind, pa, pb, base + edge.x, base + edge.y, slack[inst * EDGES + info.offset + e]);
    }
    q[edge.x] = pa + corr;
    q[edge.y] = pb - corr;
}

const BEND: u32 = 2u;

// The correction to add to a (and subtract from b) projecting one stretch or shear edge
// (cpu.rs::project_edge); ga, gb index the edge's ends in the position buffers (their
// start-of-substep positions serve the damping term); below `slack_len` it resists compression.
fn edge_correction(prm: PassParams, kind: u32, pa: vec3<f32>, pb: vec3<f32>, ga: u32, gb: u32, slack_len: f32) -> vec3<f32> {
    let d = pa - pb;
    let l = length(d);
    if l < 1e-9 {
        return vec3<f32>(0.0);
    }
    var c = l - rest_length(kind);
    var compliance = select(prm.shear, prm.stretch, kind == 0u);
    if c < 0.0 {
        if l >= slack_len {
            return vec3<f32>(0.0);
        }
        c = l - slack_len;
        compliance = prm.compression;
    }
    return distance_correction(prm, d / l, c, compliance, pa, pb, ga, gb);
}

// The same for a bending edge, which never resists compression.
fn bend_correction(prm: PassParams, pa: vec3<f32>, pb: vec3<f32>, ga: u32, gb: u32) -> vec3<f32> {
    let d = pa - pb;
    let l = length(d);
    if l < 1e-9 {
        return vec3<f32>(0.0);
    }
    return distance_correction(prm, d / l, l - rest_length(BEND), prm.bend, pa, pb, ga, gb);
}

// The XPBD step of a distance constraint with violation c along unit normal nrm, with
// stiffness-proportional damping.
fn distance_correction(prm: PassParams, nrm: vec3<f32>, c: f32, compliance: f32, pa: vec3<f32>, pb: vec3<f32>, ga: u32, gb: u32) -> vec3<f32> {
    let dt = prm.dt;
    let alpha = compliance / (dt * dt);
    let w = prm.inv_mass;
    var gamma = compliance * prm.damping / dt;
    var closing = 0.0;
    if gamma >= DAMPING_MIN {
        closing = dot(nrm, (pa - pos_in[ga].xyz) - (pb - pos_in[gb].xyz));
    } else {
        gamma = 0.0;
    }
    let dlambda = (-c - gamma * closing) / ((1.0 + gamma) * (w + w) + alpha);
    return nrm * (w * dlambda);
}

struct PassParams {
    inv_mass: f32,
    stretch: f32,
    shear: f32,
    bend: f32,
    compression: f32,
    damping: f32,
    // This substep's length, s.
    dt: f32,
}

// This substep's constraint parameters: compression turns soft and the substeps `settle_dt` long
// once the effector has lifted clear (cpu.rs::settling; `m` is the cloth's `step_motion`).
fn pass_params(prm: InstanceParams, m: StepMotion) -> PassParams {
    let compression = select(prm.compression_compliance, prm.settle_compression_compliance, m.settling != 0u);
    return PassParams(prm.inv_mass, prm.stretch_compliance, prm.shear_compliance, prm.bend_compliance, compression, prm.constraint_damping, m.dt);
}

@compute @workgroup_size(CONSTRAINT_THREADS)
fn constraints(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let inst = running[min(wid.x, step_u.running - 1u)];
    let base = inst * PARTICLES;
    if lid == 0u {
        skip = select(0u, 1u, wid.x >= step_u.running || state[inst].done != 0u);
    }
    // Done cloths skip the work (collide copies their positions); the flag is read uniformly so
    // every barrier below is reached by the whole workgroup or by none of it.
    if workgroupUniformLoad(&skip) != 0u {
        return;
    }
    let prm = params[inst];
    let pp = pass_params(prm, motion[inst]);
    for (var p = lid; p < PARTICLES; p += CONSTRAINT_THREADS) {
        q[p] = predict(pos_in[base + p].xyz, vel[base + p].xyz, prm, pp.dt);
    }
    workgroupBarrier();
    for (var k = 0u; k < solve_u.passes * solve_u.iterations; k++) {
        let info = passes[k % solve_u.passes];
        for (var e = lid; e < info.count; e += CONSTRAINT_THREADS) {
            project_edge(pp, info, e, base, inst);
        }
        workgroupBarrier();
    }
    for (var p = lid; p < PARTICLES; p += CONSTRAINT_THREADS) {
        pred[base + p] = vec4<f32>(q[p], 1.0);
    }
}

// The same as `constraints`, one invocation per cloth working in `pred` serially: no barriers,
// and SIMD lanes run different cloths in lockstep (for CPU adapters).
@compute @workgroup_size(CLOTHS_PER_GROUP)
fn constraints_per_cloth(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= step_u.running {
        return;
    }
    let inst = running[gid.x];
    if state[inst].done != 0u {
        return;
    }
    let base = inst * PARTICLES;
    let prm = params[inst];
    let pp = pass_params(prm, motion[inst]);
    for (var p = 0u; p < PARTICLES; p++) {
        pred[base + p] = vec4<f32>(predict(pos_in[base + p].xyz, vel[base + p].xyz, prm, pp.dt), 1.0);
    }
    let sbase = inst * EDGES;
    for (var k = 0u; k < solve_u.passes * solve_u.iterations; k++) {
        let info = passes[k % solve_u.passes];
        // Two loops, one of them empty, so the bending loop's body holds no compression test.
        let bend = info.kind == BEND;
        for (var e = 0u; e < select(info.count, 0u, bend); e++) {
            let edge = edges[info.offset + e];
            let a = base + edge.x;
            let b = base + edge.y;
            let pa = pred[a].xyz;
            let pb = pred[b].xyz;
            let corr = edge_correction(pp, info.kind, pa, pb, a, b, slack[sbase + info.offset + e]);
            pred[a] = vec4<f32>(pa + corr, 1.0);
            pred[b] = vec4<f32>(pb - corr, 1.0);
        }
        for (var e = 0u; e < select(0u, info.count, bend); e++) {
            let edge = edges[info.offset + e];
            let a = base + edge.x;
            let b = base + edge.y;
            let pa = pred[a].xyz;
            let pb = pred[b].xyz;
            let corr = bend_correction(pp, pa, pb, a, b);
            pred[a] = vec4<f32>(pa + corr, 1.0);
            pred[b] = vec4<f32>(pb - corr, 1.0);
        }
    }
}

// Once per run_chunk, one invocation per cloth: every edge's compression slack (`slack`), from the
// positions the motion starts from.
@compute @workgroup_size(CLOTHS_PER_GROUP)
fn edge_slack(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= step_u.running {
        return;
    }
    let inst = running[gid.x];
    let base = inst * PARTICLES;
    for (var k = 0u; k < solve_u.passes; k++) {
        let info = passes[k];
        let rest = rest_length(info.kind);
        for (var e = 0u; e < info.count; e++) {
            let edge = edges[info.offset + e];
            slack[inst * EDGES + info.offset + e] = min(length(start_pos[base + edge.x].xyz - start_pos[base + edge.y].xyz), rest);
        }
    }
}

// The stretch relaxation of the cloths just done (`running` lists them), in `pos_out` (their
// final positions), one invocation per cloth (cpu.rs::relax_stretch).
@compute @workgroup_size(CLOTHS_PER_GROUP)
fn relax(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= step_u.running {
        return;
    }
    let inst = running[gid.x];
    let prm = params[inst];
    let base = inst * PARTICLES;
    let rest = rest_length(0u);
    for (var it = 0u; it < solve_u.relax_iterations; it++) {
        for (var k = 0u; k < solve_u.passes; k++) {
            let info = passes[k];
            if info.kind != 0u {
                continue;
            }
            for (var e = 0u; e < info.count; e++) {
                let edge = edges[info.offset + e];
                let pa = pos_out[base + edge.x].xyz;
                let pb = pos_out[base + edge.y].xyz;
                let d = pa - pb;
                let l = length(d);
                let c = l - rest;
                if c > 0.0 {
                    let corr = d * (RELAX_OMEGA * 0.5 * c / l);
                    let na = pa - corr;
                    let nb = pb + corr;
                    pos_out[base + edge.x] = vec4<f32>(na.xy, max(na.z, rest_height(prm, edge.x)), 1.0);
                    pos_out[base + edge.y] = vec4<f32>(nb.xy, max(nb.z, rest_height(prm, edge.y)), 1.0);
                }
            }
        }
    }
}

// 0. Each running cloth's effector positions and substep length, once per cloth.
@compute @workgroup_size(CLOTHS_PER_GROUP)
fn step_motion(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= step_u.running {
        return;
    }
    let inst = running[gid.x];
    let prm = params[inst];
    let s0 = settle_step(prm, step_u.dt);
    let t1 = step_time(prm, s0, step_u.step + 1u, step_u.dt);
    let c0 = effector_at(prm, step_time(prm, s0, step_u.step, step_u.dt));
    let c1 = effector_at(prm, t1);
    let settling = select(0u, 1u, step_u.step >= s0);
    motion[inst] = StepMotion(c0.x, c0.y, c0.z, c1.x, c1.y, c1.z, c1.w, t1, step_dt(prm, s0, step_u.step, step_u.dt), settling, 0.0, 0.0);
}

// 4–7 for every particle but those near the effector, which `collide` queues for `effector` (see
// the top of this file: inline, the effector's triangle tests slowed every particle).
@compute @workgroup_size(PARTICLE_THREADS)
fn collide(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= step_u.running * PARTICLES {
        return;
    }
    let inst = running[gid.x / PARTICLES];
    let p = gid.x % PARTICLES;
    let base = inst * PARTICLES;
    let g = base + p;
    let x4 = pos_in[g];
    if state[inst].done != 0u {
        pos_out[g] = x4;
        return;
    }
    let prm = params[inst];
    let m = motion[inst];
    let c1 = vec3<f32>(m.c1_x, m.c1_y, m.c1_z);
    let xi = x4.xyz;
    let qi = pred[g].xyz;
    var dx = vec3<f32>(0.0);

    // 4. Tether to the effector's grip while it pushes.
    dx += tether(prm, p, qi + dx, m.t_next, c1.xy);

    // 5. Layers: the separation sim_layers.wgsl gathered along this particle's normal (zero where
    // it did not gather: flat or single-layer neighbourhoods, substeps without a layer pass).
    let layer = layer_result(g);
    let nrm = layer.xyz;
    let separation = layer.w;
    let layered = dot(nrm, nrm) > 0.5;
    if layered {
        dx += nrm * (select(prm.relaxation, prm.settle_relaxation, m.settling != 0u) * separation);
    }

    var pn = qi + dx;

    // 6. Table.
    let r = rest_height(prm, p);
    if pn.z < r {
        let depth = r - pn.z;
        pn.z = r;
        let slip = pn.xy - xi.xy;
        let sl = length(slip);
        if sl < prm.table_mu_s * depth {
            pn = vec3<f32>(xi.xy, pn.z);
        } else if sl > 0.0 {
            let kf = min(prm.table_mu_k * depth / sl, 1.0);
            pn = vec3<f32>(pn.xy - slip * kf, pn.z);
        }
    }

    // 7. The effector's neighbourhood is finished by `effector`.
    if m.c1_active > 0.5 && length(qi - c1) < EFFECTOR_REACH {
        pos_out[g] = vec4<f32>(pn, 1.0);
        queue[effector_queue() + atomicAdd(&queue_info[2], 1u)] = g;
        return;
    }
    finish(prm, g, p, xi, pn, layer, m.dt, vec4<f32>(0.0));
}

// 7. Effector against the triangles containing each queued particle (its position after 4–6 is
// in `pos_out`), then the rest of `collide`.
@compute @workgroup_size(PARTICLE_THREADS)
fn effector(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= atomicLoad(&queue_info[3]) {
        return;
    }
    let g = queue[effector_queue() + gid.x];
    let inst = g / PARTICLES;
    let p = g % PARTICLES;
    let base = inst * PARTICLES;
    let prm = params[inst];
    let m = motion[inst];
    let c0 = vec3<f32>(m.c0_x, m.c0_y, m.c0_z);
    let c1 = vec3<f32>(m.c1_x, m.c1_y, m.c1_z);
    let xi = pos_in[g].xyz;
    var pn = pos_out[g].xyz;
    let i = i32(p % GRID_N);
    let j = i32(p / GRID_N);
    let n = i32(GRID_N);
    var push = vec3<f32>(0.0);
    var hits = 0u;
    var grip = 0.0;
    for (var cj = j - 1; cj <= j; cj++) {
        for (var ci = i - 1; ci <= i; ci++) {
            if ci < 0 || cj < 0 || ci >= n - 1 || cj >= n - 1 {
                continue;
            }
            let a = u32(cj * n + ci);
            for (var t = 0u; t < 2u; t++) {
                var tri = vec3<u32>(a, a + 1u, a + GRID_N + 1u);
                if t == 1u {
                    tri = vec3<u32>(a, a + GRID_N + 1u, a + GRID_N);
                }
                var slot = 3u;
                for (var e = 0u; e < 3u; e++) {
                    if tri[e] == p {
                        slot = e;
                    }
                }
                if slot == 3u {
                    continue;
                }
                let pa = pred[base + tri.x].xyz;
                let pb = pred[base + tri.y].xyz;
                let pc = pred[base + tri.z].xyz;
                let bary = closest_barycentric(c1, pa, pb, pc);
                let near = pa * bary.x + pb * bary.y + pc * bary.z;
                let diff = near - c1;
                let dist = length(diff);
                let touch = EFFECTOR_RADIUS + prm.thickness - dist;
                if touch > 0.0 && dist > 1e-9 {
                    grip = max(grip, touch);
                    hits += 1u;
                    let pen = touch - prm.press_depth;
                    if pen > 0.0 {
                        push += diff * (pen * bary[slot] / (dist * dot(bary, bary)));
                    }
                }
            }
        }
    }
    if hits > 0u {
        pn += push / f32(hits);
        var rel = (pn - xi) - (c1 - c0);
        rel.z = 0.0;
        let rl = length(rel);
        if rl < prm.effector_mu_s * grip {
            pn -= rel;
        } else if rl > 0.0 {
            pn -= rel * min(prm.effector_mu_k * grip / rl, 1.0);
        }
    }
    let layer = layer_result(g);
    finish(prm, g, p, xi, pn, layer, m.dt, vec4<f32>(c1, 1.0));
}

// Where the effector queue starts: the second half of the queue buffer (the layer gather's
// queue, sim_layers.wgsl, is the first).
fn effector_queue() -> u32 {
    return arrayLength(&queue) / 2u;
}

// The layer gather's result for particle g: zero on substeps without a layer pass.
fn layer_result(g: u32) -> vec4<f32> {
    if step_u.collide != 0u {
        return layer_out[g];
    }
    return vec4<f32>(0.0);
}

// The end of `collide`: friction against the layer the particle rests on (`layer`, the layer
// gather's result), the table as a floor, the new position and velocity.
fn finish(prm: InstanceParams, g: u32, p: u32, xi: vec3<f32>, pn_in: vec3<f32>, layer: vec4<f32>, dt: f32, effector: vec4<f32>) {
    var pn = pn_in;
    let nrm = layer.xyz;
    let separation = layer.w;
    // Friction against the layer this particle rests on (taken as still).
    if dot(nrm, nrm) > 0.5 && separation != 0.0 {
        var slip = pn - xi;
        slip -= nrm * dot(slip, nrm);
        let sl = length(slip);
        let budget = prm.self_friction * prm.relaxation * abs(separation);
        if sl < budget {
            pn -= slip;
        } else if sl > 0.0 {
            pn -= slip * (budget / sl);
        }
    }

    // `effector`'s particles: never deeper in the sphere (centre `effector.xyz`) than the pressed
    // particle under it, whatever the triangles and the layers did (cpu.rs::collide_particle).
    if effector.w > 0.5 {
        let out = pn - effector.xyz;
        let ol = length(out);
        let floor_dist = EFFECTOR_RADIUS + prm.thickness - prm.press_depth;
        if ol < floor_dist && ol > 1e-9 {
            pn += out * ((floor_dist - ol) / ol);
        }
    }

    // Never below the table.
    pn.z = max(pn.z, rest_height(prm, p));
    pos_out[g] = vec4<f32>(pn, 1.0);
    vel[g] = vec4<f32>((pn - xi) / dt, 0.0);
}

// `c` is the effector's centre at time t (cpu.rs::tether).
fn tether(prm: InstanceParams, p: u32, q: vec3<f32>, t: f32, c: vec2<f32>) -> vec3<f32> {
    let t1 = prm.t_descend;
    if t <= t1 || t > t1 + prm.t_push + prm.t_dwell {
        return vec3<f32>(0.0);
    }
    let anchor = vec3<f32>(c.x, c.y, prm.thickness);
    let rest = rest_xy(p);
    let reach = length(vec2<f32>(rest.x - prm.grip_x, rest.y - prm.grip_y)) + TETHER_SLACK;
    let d = q - anchor;
    let l = length(d);
    if l <= reach {
        return vec3<f32>(0.0);
    }
    return d * ((reach - l) / l);
}

fn closest_barycentric(p: vec3<f32>, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>) -> vec3<f32> {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return vec3<f32>(1.0, 0.0, 0.0);
    }
    let bp = p - b;
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return vec3<f32>(0.0, 1.0, 0.0);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return vec3<f32>(1.0 - v, v, 0.0);
    }
    let cp = p - c;
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return vec3<f32>(0.0, 0.0, 1.0);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return vec3<f32>(1.0 - w, 0.0, w);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return vec3<f32>(0.0, 1.0 - w, w);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    return vec3<f32>(1.0 - v - w, v, w);
}
