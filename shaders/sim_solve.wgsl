// One XPBD substep for every particle of every cloth, gathered per particle (no float atomics).
// The numbered steps match src/sim/cpu.rs::solve_particle.

@group(0) @binding(0) var<uniform> step_u: StepUniform;
@group(0) @binding(1) var<storage, read> params: array<InstanceParams>;
@group(0) @binding(2) var<storage, read> state: array<InstanceState>;
@group(0) @binding(3) var<storage, read> pos_in: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> vel_in: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> pos_out: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> vel_out: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read> grid_count: array<u32>;
@group(0) @binding(8) var<storage, read> grid_slot: array<u32>;

fn pred(base: u32, q: u32, prm: InstanceParams, dt: f32) -> vec3<f32> {
    return predict(pos_in[base + q].xyz, vel_in[base + q].xyz, prm, dt);
}

@compute @workgroup_size(128)
fn solve(@builtin(global_invocation_id) gid: vec3<u32>) {
    let g = gid.x;
    if g >= step_u.instances * PARTICLES {
        return;
    }
    let inst = g / PARTICLES;
    let p = g % PARTICLES;
    let base = inst * PARTICLES;
    let x4 = pos_in[g];
    if state[inst].done != 0u {
        pos_out[g] = x4;
        vel_out[g] = vel_in[g];
        return;
    }
    let prm = params[inst];
    let dt = step_u.dt;
    let xi = x4.xyz;
    let pi = pred(base, p, prm, dt);
    let i = i32(p % GRID_N);
    let j = i32(p / GRID_N);
    let n = i32(GRID_N);
    let w = prm.inv_mass;

    // 2. Distance constraints.
    var dx = vec3<f32>(0.0);
    for (var k = 0u; k < 12u; k++) {
        let o = stencil(k);
        let ni = i + o.x;
        let nj = j + o.y;
        if ni < 0 || nj < 0 || ni >= n || nj >= n {
            continue;
        }
        let d = pi - pred(base, u32(nj * n + ni), prm, dt);
        let l = length(d);
        if l < 1e-9 {
            continue;
        }
        let kind = u32(o.z);
        var compliance = prm.bend_compliance;
        if kind == 0u {
            compliance = prm.stretch_compliance;
        } else if kind == 1u {
            compliance = prm.shear_compliance;
        }
        let alpha = compliance / (dt * dt);
        let lambda = -(l - rest_length(kind)) / (w + w + alpha);
        dx += d * (prm.relaxation * w * lambda / l);
    }

    // 2b. Buckling of compressed rows and columns (src/sim/cpu.rs::buckle).
    for (var axis = 0; axis < 2; axis++) {
        let o = vec2<i32>(1 - axis, axis);
        let ai = i - o.x;
        let aj = j - o.y;
        let bi = i + o.x;
        let bj = j + o.y;
        if ai < 0 || aj < 0 || bi >= n || bj >= n {
            continue;
        }
        dx += buckle(pi, pred(base, u32(aj * n + ai), prm, dt), pred(base, u32(bj * n + bi), prm, dt)) * (prm.relaxation * BUCKLE_WEIGHT);
    }

    // 3. Self-collision over the 3×3 hash cells around this particle, in fixed point.
    let home = hash_cell(xi);
    var acc = vec3<i32>(0);
    let reach = select(-2, 1, step_u.collide != 0u);
    for (var oy = -1; oy <= reach; oy++) {
        for (var ox = -1; ox <= 1; ox++) {
            let c = (home + vec2<i32>(ox, oy)) & vec2<i32>(i32(HASH_DIM) - 1);
            let cell = inst * HASH_CELLS + u32(c.y) * HASH_DIM + u32(c.x);
            let count = min(grid_count[cell], HASH_CAPACITY);
            for (var s = 0u; s < count; s++) {
                let q = grid_slot[cell * HASH_CAPACITY + s];
                let qi = i32(q % GRID_N);
                let qj = i32(q / GRID_N);
                if abs(qi - i) <= 1 && abs(qj - j) <= 1 {
                    continue;
                }
                let d = pi - pred(base, q, prm, dt);
                let l = length(d);
                if l >= prm.self_distance || l < 1e-9 {
                    continue;
                }
                let cc = d * (0.5 * prm.relaxation * (prm.self_distance - l) / l);
                acc += vec3<i32>(floor(cc * FIXED_SCALE + 0.5));
            }
        }
    }
    dx += vec3<f32>(acc) / FIXED_SCALE;

    var pn = pi + dx;

    // 4. Table.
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

    // 5. Effector against the triangles containing this particle.
    let c0 = effector_at(prm, f32(step_u.step) * dt);
    let c1 = effector_at(prm, f32(step_u.step + 1u) * dt);
    // Only particles within reach of a triangle the effector can touch look at their triangles.
    if c1.w > 0.5 && length(pi - c1.xyz) < EFFECTOR_REACH {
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
                    let pa = pred(base, tri.x, prm, dt);
                    let pb = pred(base, tri.y, prm, dt);
                    let pc = pred(base, tri.z, prm, dt);
                    let bary = closest_barycentric(c1.xyz, pa, pb, pc);
                    let q = pa * bary.x + pb * bary.y + pc * bary.z;
                    let diff = q - c1.xyz;
                    let dist = length(diff);
                    let pen = EFFECTOR_RADIUS + prm.thickness - dist;
                    if pen > 0.0 && dist > 1e-9 {
                        push += diff * (pen * bary[slot] / (dist * dot(bary, bary)));
                        hits += 1u;
                        grip = max(grip, pen);
                    }
                }
            }
        }
        if hits > 0u {
            let corr = push / f32(hits);
            let dn = length(corr);
            pn += corr;
            if dn > 0.0 {
                let nrm = corr / dn;
                var rel = (pn - xi) - (c1.xyz - c0.xyz);
                rel -= nrm * dot(rel, nrm);
                let rl = length(rel);
                if rl < prm.effector_mu_s * grip {
                    pn -= rel;
                } else if rl > 0.0 {
                    pn -= rel * min(prm.effector_mu_k * grip / rl, 1.0);
                }
            }
        }
    }

    // 6. Never below the table.
    pn.z = max(pn.z, r);
    pos_out[g] = vec4<f32>(pn, 1.0);
    vel_out[g] = vec4<f32>((pn - xi) / dt, 0.0);
}

fn buckle(p: vec3<f32>, a: vec3<f32>, b: vec3<f32>) -> vec3<f32> {
    let c = b - a;
    let d = length(c);
    if d >= 2.0 * CELL * (1.0 - BUCKLE_STRAIN) || d < 1e-9 {
        return vec3<f32>(0.0);
    }
    let ch = c / d;
    let o = p - (a + b) * 0.5;
    let perp = o - ch * dot(o, ch);
    let h = sqrt(CELL * CELL - 0.25 * d * d);
    let pl = length(perp);
    if pl > 0.25 * h {
        return vec3<f32>(0.0);
    }
    let up = vec3<f32>(0.0, 0.0, 1.0) - ch * ch.z;
    let ul = length(up);
    if ul < 1e-6 {
        return vec3<f32>(0.0);
    }
    let dir = up / ul;
    return dir * h - perp;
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
