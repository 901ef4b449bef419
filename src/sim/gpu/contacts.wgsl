// Contacts, steps 4–7 (src/sim/cpu/contacts.rs), in the same module as solve.wgsl and bound
// alike: `collide` for every particle, `effector` for those it queued near the effector.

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
    dx += tether(prm, p, qi + dx, m.t_next, c1);

    // 5. Layers: the separation layers.wgsl gathered along this particle's normal (zero where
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
    if m.c1_active > 0.5 && length(qi - c1) < prm.effector_reach {
        pos_out[g] = vec4<f32>(pn, 1.0);
        queue[effector_queue() + atomicAdd(&queue_info[2], 1u)] = g;
        return;
    }
    finish(prm, g, p, xi, pn, layer, m.dt, m.settling != 0u, vec4<f32>(0.0));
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
    finish(prm, g, p, xi, pn, layer, m.dt, m.settling != 0u, vec4<f32>(c1, 1.0));
}

// Where the effector queue starts: the second half of the queue buffer (the layer gather's
// queue, layers.wgsl, is the first).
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
// gather's result), the table as a floor, the new position and velocity (inelastic along a layer
// contact's normal while `settling`).
fn finish(prm: InstanceParams, g: u32, p: u32, xi: vec3<f32>, pn_in: vec3<f32>, layer: vec4<f32>, dt: f32, settling: bool, effector: vec4<f32>) {
    var pn = pn_in;
    let nrm = layer.xyz;
    let separation = layer.w;
    let contact = dot(nrm, nrm) > 0.5 && separation != 0.0;
    // Friction against the layer this particle rests on (taken as still).
    if contact {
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
    // particle under it, whatever the triangles and the layers did (cpu::collide_particle).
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
    var v = (pn - xi) / dt;
    if settling && contact {
        v -= nrm * dot(v, nrm);
    }
    vel[g] = vec4<f32>(v, 0.0);
}

// `c` is the effector's centre at time t (cpu::tether).
fn tether(prm: InstanceParams, p: u32, q: vec3<f32>, t: f32, c: vec3<f32>) -> vec3<f32> {
    let t1 = prm.t_descend;
    if t <= t1 || t > t1 + prm.t_push + prm.t_dwell {
        return vec3<f32>(0.0);
    }
    // Raised with the grip (c.z is press_z exactly while a press drags).
    let anchor = vec3<f32>(c.x, c.y, prm.thickness + (c.z - prm.press_z));
    let rest = rest_xy(prm, p);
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
