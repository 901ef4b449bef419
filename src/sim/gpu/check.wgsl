// Every few substeps: one workgroup per cloth measures speed and health, and decides whether the
// cloth is done (settled, past the settle cap, or non-finite). Mirrors cpu::check_stats
// and apply_check.

const CHECK_THREADS: u32 = 64u;
var<workgroup> red: array<vec4<f32>, CHECK_THREADS>;
var<workgroup> red_flags: array<u32, CHECK_THREADS>;
var<workgroup> red_off_grip: array<f32, CHECK_THREADS>;

@compute @workgroup_size(64)
fn check(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    if wid.x >= step_u.running {
        return;
    }
    let inst = running[wid.x];
    let prm = params[inst];
    let base = inst * PARTICLES;
    let s0 = settle_step(prm, step_u.dt);
    let t = step_time(prm, s0, step_u.step, step_u.dt);
    let c = effector_at(prm, t);
    let elapsed = t - step_time(prm, s0, state[inst].last_check_step, step_u.dt);
    // x: speed, y: strain, z: ground penetration, w: effector penetration.
    var m = vec4<f32>(0.0);
    // Strain of the edges away from the grip (cpu::check_stats).
    var off_grip = 0.0;
    var flags = 0u;
    for (var p = lid; p < PARTICLES; p += CHECK_THREADS) {
        let x4 = pos[base + p];
        let v4 = vel[base + p];
        if !is_finite_vec(x4) || !is_finite_vec(v4) {
            flags |= 1u;
            continue;
        }
        let xi = x4.xyz;
        m.x = max(m.x, length(xi - anchor[base + p].xyz) / elapsed);
        anchor[base + p] = x4;
        let grip_i = at_grip(prm, xi, c);
        if p % GRID_N + 1u < GRID_N {
            let e = edge_strains(prm, xi, pos[base + p + 1u].xyz, prm.cell_x, grip_i, c);
            m.y = max(m.y, e.x);
            off_grip = max(off_grip, e.y);
        }
        if p / GRID_N + 1u < GRID_N {
            let e = edge_strains(prm, xi, pos[base + p + GRID_N].xyz, prm.cell_y, grip_i, c);
            m.y = max(m.y, e.x);
            off_grip = max(off_grip, e.y);
        }
        m.z = max(m.z, rest_height(prm, p) - xi.z);
        if c.w > 0.5 {
            m.w = max(m.w, EFFECTOR_RADIUS + prm.thickness - length(xi - c.xyz));
        }
    }
    if lid == 0u && grid_overflow[inst] != 0u {
        flags |= 2u;
    }
    red[lid] = m;
    red_flags[lid] = flags;
    red_off_grip[lid] = off_grip;
    workgroupBarrier();
    for (var s = CHECK_THREADS / 2u; s > 0u; s = s / 2u) {
        if lid < s {
            red[lid] = max(red[lid], red[lid + s]);
            red_flags[lid] = red_flags[lid] | red_flags[lid + s];
            red_off_grip[lid] = max(red_off_grip[lid], red_off_grip[lid + s]);
        }
        workgroupBarrier();
    }
    if lid != 0u {
        return;
    }
    var st = state[inst];
    if st.done != 0u {
        return;
    }
    let r = red[0];
    let f = red_flags[0];
    st.max_speed = r.x;
    st.last_check_step = step_u.step;
    st.max_strain = max(st.max_strain, r.y);
    st.max_strain_off_grip = max(st.max_strain_off_grip, red_off_grip[0]);
    st.max_ground_penetration = max(st.max_ground_penetration, r.z);
    st.max_effector_penetration = max(st.max_effector_penetration, r.w);
    if (f & 2u) != 0u {
        st.hash_overflow = 1u;
    }
    let t_settle = settle_start(prm);
    if (f & 1u) != 0u {
        st.non_finite = 1u;
        st.done = 1u;
    } else if t >= t_settle && r.x < prm.settle_speed {
        st.done = 1u;
        st.settled = 1u;
    } else if t >= t_settle + prm.t_settle_max {
        st.done = 1u;
    }
    if st.done != 0u {
        st.done_step = step_u.step;
    }
    state[inst] = st;
}

// Whether `x` is at the grip: within the cloth's grip zone of the effector's centre while it is
// in play (`c.w`).
fn at_grip(prm: InstanceParams, x: vec3<f32>, c: vec4<f32>) -> bool {
    return c.w > 0.5 && length(x - c.xyz) < prm.grip_zone;
}

// The strain of the structural edge from `xi` to `y`, `rest` long at rest, and the same where
// neither end is at the grip, else 0 (`grip_i`: whether `xi` is).
fn edge_strains(prm: InstanceParams, xi: vec3<f32>, y: vec3<f32>, rest: f32, grip_i: bool, c: vec4<f32>) -> vec2<f32> {
    let strain = length(xi - y) / rest - 1.0;
    return vec2<f32>(strain, select(strain, 0.0, grip_i || at_grip(prm, y, c)));
}
