// Layer separation for one substep, between the constraint passes and `collide` (solve.wgsl):
// `mark` queues the particles whose neighbourhood holds another layer, `schedule` sizes an indirect
// dispatch to the queue, and the layer gather runs on the queued particles only. `mark`,
// `schedule` and `gather_build` (which lists each queued particle's candidates) run when the hash
// grid is rebuilt (grid.wgsl); the queue, its dispatch size and the lists are kept until the
// next rebuild, as the grid is, and `gather` runs on the other layer passes.
// Queued particles are packed, so the SIMD lanes of a CPU adapter (and the warps of a GPU) are not
// spent waiting on the ~85 % of particles a flat or single-layer neighbourhood lets skip it. Each
// particle's result depends only on its own gather, so the queue's order (set by atomics) changes
// nothing: results are bit-identical to gathering inline, unless a layer list overflowed
// (cloth::LAYER_LIST_CAPACITY). Mirrors cpu::layer_candidates and cpu::layer_intrusion.

@compute @workgroup_size(PARTICLE_THREADS)
fn mark(@builtin(global_invocation_id) gid: vec3<u32>) {
    let g = running_particle(gid.x);
    if g == NO_PARTICLE {
        return;
    }
    let inst = g / PARTICLES;
    let p = g % PARTICLES;
    layer_out[g] = vec4<f32>(0.0);
    let i = i32(p % GRID_N);
    let j = i32(p / GRID_N);
    if !only_grid_neighbours(inst, home_cell(g), i, j) {
        queue[atomicAdd(&queue_info[0], 1u)] = g;
    }
}

@compute @workgroup_size(1)
fn schedule() {
    size_dispatch(0u);
}

@compute @workgroup_size(1)
fn schedule_effector() {
    size_dispatch(1u);
}

// Queue q (0: the gather's, 1: the effector's): its length for the dispatch, the count reset for
// the next, and the dispatch size in workgroups.
fn size_dispatch(q: u32) {
    let n = atomicExchange(&queue_info[2u * q], 0u);
    atomicStore(&queue_info[2u * q + 1u], n);
    gather_size[3u * q] = (n + PARTICLE_THREADS - 1u) / PARTICLE_THREADS;
    gather_size[3u * q + 1u] = 1u;
    gather_size[3u * q + 2u] = 1u;
}

// The particle's cell in the grid: `mark` and `gather_build` run on the substep that builds it,
// from these same start-of-substep positions (grid.wgsl's `insert`).
fn home_cell(g: u32) -> vec2<i32> {
    return hash_cell(pos_in[g].xyz, params[g / PARTICLES].hash_cell);
}

// At a grid rebuild: lists the particles of other layers in the 3×3 hash cells around the one this
// particle is in that lie within a cell sideways (at the start of the substep), then gathers over
// that list as `gather` does. Until the next rebuild `gather` tests these only: a layer within
// reach then is one of them as long as neither particle of a pair drifted more than GRID_DRIFT
// (the argument that sizes the cells), and the list is a few particles where the cells hold ~40,
// most of them this particle's own grid neighbours. Mirrors cpu::layer_candidates.
@compute @workgroup_size(PARTICLE_THREADS)
fn gather_build(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= atomicLoad(&queue_info[1]) {
        return;
    }
    let g = queue[gid.x];
    let inst = g / PARTICLES;
    let p = g % PARTICLES;
    let base = inst * PARTICLES;
    let xi = pos_in[g].xy;
    let i = i32(p % GRID_N);
    let j = i32(p / GRID_N);
    let home = home_cell(g);
    let reach_sq = params[inst].layer_list_reach_sq;
    let list = gid.x * LAYER_LIST_WORDS;
    var n = 0u;
    for (var oy = -1; oy <= 1; oy++) {
        for (var ox = -1; ox <= 1; ox++) {
            let cell = cell_index(inst, wrap_cell(home + vec2<i32>(ox, oy)));
            let count = min(grid_count[cell], HASH_CAPACITY);
            for (var s = 0u; s < count; s++) {
                let o = grid_slot[cell * HASH_CAPACITY + s];
                let oi = i32(o % GRID_N);
                let oj = i32(o / GRID_N);
                if abs(oi - i) <= SELF_EXCLUDE && abs(oj - j) <= SELF_EXCLUDE {
                    continue;
                }
                let d = xi - pos_in[base + o].xy;
                if !(d.x * d.x + d.y * d.y < reach_sq) {
                    continue;
                }
                if n < LAYER_LIST_CAPACITY {
                    let w = list + 1u + n / 2u;
                    if n % 2u == 0u {
                        layer_list[w] = o;
                    } else {
                        layer_list[w] |= o << 16u;
                    }
                }
                n++;
            }
        }
    }
    if n > LAYER_LIST_CAPACITY {
        grid_overflow[inst] = 1u;
    }
    layer_list[list] = min(n, LAYER_LIST_CAPACITY);
    gather_listed(gid.x, g);
}

@compute @workgroup_size(PARTICLE_THREADS)
fn gather(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= atomicLoad(&queue_info[1]) {
        return;
    }
    gather_listed(gid.x, queue[gid.x]);
}

// Keep other layers `self_distance` away along this particle's normal: the candidates listed for
// queue slot k at the last rebuild, on the side where they were at the start of the substep (so a
// layer cannot be pushed through); the deepest intrusion from each side counts (a max, so the
// list's order cannot change the result).
fn gather_listed(k: u32, g: u32) {
    let inst = g / PARTICLES;
    let p = g % PARTICLES;
    let base = inst * PARTICLES;
    let nrm4 = surface_normal(base, i32(p % GRID_N), i32(p / GRID_N));
    if nrm4.w < 0.5 {
        // The queue outlives this substep: clear what an earlier one left.
        layer_out[g] = vec4<f32>(0.0);
        return;
    }
    let nrm = nrm4.xyz;
    let self_distance = params[inst].self_distance;
    let reach = params[inst].layer_reach;
    let xi = pos_in[g].xyz;
    let qi = pred[g].xyz;
    let list = k * LAYER_LIST_WORDS;
    let n = layer_list[list];
    var lift = vec2<f32>(0.0); // deepest intrusion from the +normal and the −normal side
    for (var s = 0u; s < n; s++) {
        let o = base + ((layer_list[list + 1u + s / 2u] >> (16u * (s % 2u))) & 0xffffu);
        let d = qi - pred[o].xyz;
        let h = dot(d, nrm);
        if length(d - nrm * h) >= reach {
            continue;
        }
        let h0 = dot(xi - pos_in[o].xyz, nrm);
        var above = h >= 0.0;
        if h0 != 0.0 {
            above = h0 > 0.0;
        }
        if above {
            lift.x = max(lift.x, self_distance - h);
        } else {
            lift.y = max(lift.y, self_distance + h);
        }
    }
    layer_out[g] = vec4<f32>(nrm, lift.x - lift.y);
}

// Whether every particle in the 3×3 hash cells around `home` is within SELF_EXCLUDE grid steps of
// (i, j), so the gather would skip them all: it then changes nothing and is not run. A flat
// cloth passes (a cell is wider than a grid step); folds, bunching and the grid's wrap do not.
fn only_grid_neighbours(inst: u32, home: vec2<i32>, i: i32, j: i32) -> bool {
    var rows = 0u;
    var cols = 0u;
    for (var oy = -1; oy <= 1; oy++) {
        for (var ox = -1; ox <= 1; ox++) {
            let cell = cell_index(inst, wrap_cell(home + vec2<i32>(ox, oy)));
            rows |= grid_span[2u * cell];
            cols |= grid_span[2u * cell + 1u];
        }
    }
    return (rows & ~grid_window(j)) == 0u && (cols & ~grid_window(i)) == 0u;
}

// Bits k − SELF_EXCLUDE ..= k + SELF_EXCLUDE, clipped to the grid.
fn grid_window(k: i32) -> u32 {
    let lo = u32(max(k - SELF_EXCLUDE, 0));
    let hi = u32(min(k + SELF_EXCLUDE, i32(GRID_N) - 1));
    return ((2u << hi) - 1u) & ~((1u << lo) - 1u);
}

// Unit normal of the cloth at particle (i, j) in xyz, w = 1 when defined (cpu::surface_normal).
fn surface_normal(base: u32, i: i32, j: i32) -> vec4<f32> {
    let n = i32(GRID_N);
    let r = u32(j * n + min(i + 1, n - 1));
    let l = u32(j * n + max(i - 1, 0));
    let u = u32(min(j + 1, n - 1) * n + i);
    let d = u32(max(j - 1, 0) * n + i);
    let c = cross(pred[base + r].xyz - pred[base + l].xyz, pred[base + u].xyz - pred[base + d].xyz);
    let len = length(c);
    if len > 1e-12 {
        return vec4<f32>(c / len, 1.0);
    }
    return vec4<f32>(0.0);
}
