// Shared by the simulation shaders. The Rust side prepends the constants
// (cloth::wgsl_constants, sim::cpu::wgsl_constants) and the struct declarations (sim::layout);
// src/sim/cpu/ is the CPU twin of every function here.

fn texture01(p: u32) -> f32 {
    var x = p * 747796405u + 2891336453u;
    x = ((x >> ((x >> 28u) + 4u)) ^ x) * 277803737u;
    x = (x >> 22u) ^ x;
    return f32(x >> 8u) * (1.0 / 16777216.0);
}

// Flat rest position of particle p of cloth `prm` (cloth::Material::rest_xy).
fn rest_xy(prm: InstanceParams, p: u32) -> vec2<f32> {
    return vec2<f32>(prm.corner_x + f32(p % GRID_N) * prm.cell_x, prm.corner_y + f32(p / GRID_N) * prm.cell_y);
}

fn rest_height(prm: InstanceParams, p: u32) -> f32 {
    return prm.thickness + prm.roughness * texture01(p);
}

fn predict(x: vec3<f32>, v: vec3<f32>, prm: InstanceParams, dt: f32) -> vec3<f32> {
    let vd = v * (1.0 - prm.damping * dt) - vec3<f32>(0.0, 0.0, prm.gravity * dt);
    return x + vd * dt;
}

// The particle (global index) of invocation `k` of a per-particle kernel over the running cloths,
// or NO_PARTICLE past their end or for a done cloth. Reads step_u, running and state, which every
// simulation shader declares.
const NO_PARTICLE: u32 = 0xffffffffu;
fn running_particle(k: u32) -> u32 {
    if k >= step_u.running * PARTICLES {
        return NO_PARTICLE;
    }
    let inst = running[k / PARTICLES];
    if state[inst].done != 0u {
        return NO_PARTICLE;
    }
    return inst * PARTICLES + k % PARTICLES;
}

// Time from the start until the lift ends and settling begins, s (scenario.rs::settle_start).
fn settle_start(prm: InstanceParams) -> f32 {
    return prm.t_descend + prm.t_push + prm.t_dwell + prm.t_lift;
}

// First substep of settling when the motion's substeps are dt long (scenario.rs::settle_step).
fn settle_step(prm: InstanceParams, dt: f32) -> u32 {
    let t = settle_start(prm);
    var s = u32(max(floor(t / dt) - 1.0, 0.0));
    while f32(s) * dt <= t {
        s += 1u;
    }
    return s;
}

// Start time of substep `step`, settling from substep s0, s (scenario.rs::step_time).
fn step_time(prm: InstanceParams, s0: u32, step: u32, dt: f32) -> f32 {
    if step <= s0 {
        return f32(step) * dt;
    }
    return f32(s0) * dt + f32(step - s0) * prm.settle_dt;
}

// Length of substep `step`, settling from substep s0, s (scenario.rs::step_dt).
fn step_dt(prm: InstanceParams, s0: u32, step: u32, dt: f32) -> f32 {
    return select(dt, prm.settle_dt, step >= s0);
}

// Share of grip_lift the grip is raised to at share s of the drag (cpu::lift_share).
fn lift_share(s: f32) -> f32 {
    return min(min(s, 1.0 - s) / LIFT_RAMP, 1.0);
}

// Effector centre at time t in xyz, w = 1 while it is in play.
fn effector_at(prm: InstanceParams, t: f32) -> vec4<f32> {
    let start = vec2<f32>(prm.start_x, prm.start_y);
    let end = vec2<f32>(prm.end_x, prm.end_y);
    let t1 = prm.t_descend;
    let t2 = t1 + prm.t_push;
    let t2d = t2 + prm.t_dwell;
    let t3 = t2d + prm.t_lift;
    if t <= t1 {
        let s = t / prm.t_descend;
        return vec4<f32>(start, prm.hover_z + (prm.press_z - prm.hover_z) * s, 1.0);
    } else if t <= t2 {
        let s = (t - t1) / prm.t_push;
        return vec4<f32>(start + (end - start) * s, prm.press_z + prm.grip_lift * lift_share(s), 1.0);
    } else if t <= t2d {
        return vec4<f32>(end, prm.press_z, 1.0);
    } else if t <= t3 {
        let s = (t - t2d) / prm.t_lift;
        return vec4<f32>(end, prm.press_z + (prm.hover_z - prm.press_z) * s, 1.0);
    }
    return vec4<f32>(end, prm.hover_z, 0.0);
}

fn is_finite_vec(p: vec4<f32>) -> bool {
    // Bit test rather than x != x, which a compiler may fold away.
    for (var k = 0u; k < 4u; k++) {
        let bits = bitcast<u32>(p[k]);
        if (bits & 0x7f800000u) == 0x7f800000u || abs(p[k]) >= FINITE_LIMIT {
            return false;
        }
    }
    return true;
}

// A hash cell index wrapped into 0..HASH_DIM (a Euclidean remainder, like Rust's rem_euclid).
fn wrap_cell(c: vec2<i32>) -> vec2<i32> {
    let d = vec2<i32>(i32(HASH_DIM));
    return ((c % d) + d) % d;
}

// The wrapped hash cell of `x` in a grid of `side`-wide cells (InstanceParams::hash_cell).
fn hash_cell(x: vec3<f32>, side: f32) -> vec2<i32> {
    let c = vec2<i32>(floor(x.xy / side));
    return wrap_cell(c);
}

// Index into cloth `inst`'s slice of the hash-grid buffers of wrapped cell `c`.
fn cell_index(inst: u32, c: vec2<i32>) -> u32 {
    return inst * HASH_CELLS + u32(c.y) * HASH_DIM + u32(c.x);
}
