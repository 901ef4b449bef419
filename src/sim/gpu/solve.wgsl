// One XPBD substep, mirroring src/sim/cpu/: `step_motion` (each cloth's effector and clock, once
// per cloth), `constraints` or `constraints_per_cloth` (1–2: predict and the conflict-free
// constraint passes, one workgroup or one invocation per cloth), `collide` (4–6 and the end of 7:
// a per-particle gather, no float atomics; it queues the particles near the effector) and
// `effector` (7 for those), with the layer gather between constraints and collide
// (layers.wgsl). Also here: `edge_slack` (once per run_chunk, before the first substep) and
// `relax` (the stretch relaxation of cloths that are done).
// On a CPU adapter (lavapipe) a big kernel is slow for every invocation, even where its heavy
// branch is not taken (measured: `collide` with the effector's triangle tests inline took 31 ms a
// substep at 1000 cloths, 17 ms without them, though they run for ~20 particles of 676): work
// that only some particles need gets its own queue and dispatch, and what is the same for a whole
// cloth is computed once per cloth.

// 1–2. One workgroup per cloth: predict into workgroup memory, project every constraint pass there
// (a barrier between passes), write the result to `pred`. One dispatch instead of thirteen.
const CONSTRAINT_THREADS: u32 = 64u;
var<workgroup> q: array<vec3<f32>, PARTICLES>;
var<workgroup> skip: u32;

// Projects edge e of pass `info` (a conflict-free pass: its edges share no particle), whose
// edges are `rest` long at rest.
fn project_edge(prm: PassParams, info: PassUniform, rest: f32, e: u32, base: u32, inst: u32) {
    let edge = edges[info.offset + e];
    let pa = q[edge.x];
    let pb = q[edge.y];
    var corr: vec3<f32>;
    if info.kind == BEND {
        corr = bend_correction(prm, rest, pa, pb, base + edge.x, base + edge.y);
    } else {
        corr = edge_correction(prm, info.kind, rest, pa, pb, base + edge.x, base + edge.y, slack[inst * EDGES + info.offset + e]);
    }
    q[edge.x] = pa + corr;
    q[edge.y] = pb - corr;
}

const BEND: u32 = 2u;

// Rest length of pass `info`'s edges in cloth `prm`, m (cloth::Material::rest_length).
fn pass_rest(prm: InstanceParams, info: PassUniform) -> f32 {
    let cell = select(prm.cell_x, prm.cell_y, info.along_y != 0u);
    if info.kind == 1u {
        return prm.cell_diagonal;
    }
    return select(cell, 2.0 * cell, info.kind == BEND);
}

// The correction to add to a (and subtract from b) projecting one stretch or shear edge `rest`
// long at rest (cpu::project_edge); ga, gb index the edge's ends in the position buffers (their
// start-of-substep positions serve the damping term); below `slack_len` it resists compression.
fn edge_correction(prm: PassParams, kind: u32, rest: f32, pa: vec3<f32>, pb: vec3<f32>, ga: u32, gb: u32, slack_len: f32) -> vec3<f32> {
    let d = pa - pb;
    let l = length(d);
    if l < 1e-9 {
        return vec3<f32>(0.0);
    }
    var c = l - rest;
    var compliance = select(prm.shear, prm.stretch, kind == 0u);
    if c < 0.0 {
        // While settling, resisted (softly) below about the rest length too (cpu::project_edge).
        let slack = max(slack_len, prm.slack_floor * rest);
        if l >= slack {
            return vec3<f32>(0.0);
        }
        c = l - slack;
        compliance = prm.compression;
    }
    return distance_correction(prm, d / l, c, compliance, pa, pb, ga, gb);
}

// The same for a bending edge, which never resists compression.
fn bend_correction(prm: PassParams, rest: f32, pa: vec3<f32>, pb: vec3<f32>, ga: u32, gb: u32) -> vec3<f32> {
    let d = pa - pb;
    let l = length(d);
    if l < 1e-9 {
        return vec3<f32>(0.0);
    }
    return distance_correction(prm, d / l, l - rest, prm.bend, pa, pb, ga, gb);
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
    // Share of the rest length below which compression is resisted whatever the start (0 while
    // the effector is in play, SETTLE_SLACK while settling).
    slack_floor: f32,
    damping: f32,
    // This substep's length, s.
    dt: f32,
}

// This substep's constraint parameters: compression turns soft and the substeps `settle_dt` long
// once the effector has lifted clear (cpu::settling; `m` is the cloth's `step_motion`).
fn pass_params(prm: InstanceParams, m: StepMotion) -> PassParams {
    let compression = select(prm.compression_compliance, prm.settle_compression_compliance, m.settling != 0u);
    let slack_floor = select(0.0, SETTLE_SLACK, m.settling != 0u);
    return PassParams(prm.inv_mass, prm.stretch_compliance, prm.shear_compliance, prm.bend_compliance, compression, slack_floor, prm.constraint_damping, m.dt);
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
        let rest = pass_rest(prm, info);
        for (var e = lid; e < info.count; e += CONSTRAINT_THREADS) {
            project_edge(pp, info, rest, e, base, inst);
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
        let rest = pass_rest(prm, info);
        // Two loops, one of them empty, so the bending loop's body holds no compression test.
        let bend = info.kind == BEND;
        for (var e = 0u; e < select(info.count, 0u, bend); e++) {
            let edge = edges[info.offset + e];
            let a = base + edge.x;
            let b = base + edge.y;
            let pa = pred[a].xyz;
            let pb = pred[b].xyz;
            let corr = edge_correction(pp, info.kind, rest, pa, pb, a, b, slack[sbase + info.offset + e]);
            pred[a] = vec4<f32>(pa + corr, 1.0);
            pred[b] = vec4<f32>(pb - corr, 1.0);
        }
        for (var e = 0u; e < select(0u, info.count, bend); e++) {
            let edge = edges[info.offset + e];
            let a = base + edge.x;
            let b = base + edge.y;
            let pa = pred[a].xyz;
            let pb = pred[b].xyz;
            let corr = bend_correction(pp, rest, pa, pb, a, b);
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
    let prm = params[inst];
    for (var k = 0u; k < solve_u.passes; k++) {
        let info = passes[k];
        let rest = pass_rest(prm, info);
        for (var e = 0u; e < info.count; e++) {
            let edge = edges[info.offset + e];
            slack[inst * EDGES + info.offset + e] = min(length(start_pos[base + edge.x].xyz - start_pos[base + edge.y].xyz), rest);
        }
    }
}

// The stretch relaxation of the cloths just done (`running` lists them), in `pos_out` (their
// final positions), one invocation per cloth (cpu::relax_stretch).
@compute @workgroup_size(CLOTHS_PER_GROUP)
fn relax(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= step_u.running {
        return;
    }
    let inst = running[gid.x];
    let prm = params[inst];
    let base = inst * PARTICLES;
    for (var it = 0u; it < solve_u.relax_iterations; it++) {
        for (var k = 0u; k < solve_u.passes; k++) {
            let info = passes[k];
            if info.kind != 0u {
                continue;
            }
            let rest = pass_rest(prm, info);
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

