// Layer separation for one substep, between the constraint passes and `collide` (solve.wgsl):
// `mark` queues the particles whose neighbourhood holds another layer, `schedule` sizes an indirect
// dispatch to the queue, and the layer gather runs on the queued particles only. `mark`,
// `schedule` and `gather_build` (which lists each queued particle's candidates) run when the hash
// grid is rebuilt (grid.wgsl); the queue, its dispatch size and the lists are kept until the
// next rebuild, as the grid is, and `gather` runs on the other layer passes.
// Queued particles are packed, so the SIMD lanes of a CPU adapter (and the warps of a GPU) are not
// spent waiting on the ~85 % of particles a flat or single-layer neighbourhood lets skip it. Each
// particle's result depends only on its own gather, so the queue's order (set by atomics) changes
// nothing: results are bit-identical to gathering inline, overflowing cells and lists included
// (`gather_build`). Mirrors cpu::layer_lists and cpu::layer_intrusion.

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
// most of them this particle's own grid neighbours. Mirrors cpu::layer_lists, overflow included:
// where one of the nine cells holds more particles than its slots, the cloth's particles are
// scanned instead (the same candidates, none lost), and a list with more candidates than it holds
// keeps the LAYER_LIST_CAPACITY lowest indices, whatever order the atomics filled the cells in.
@compute @workgroup_size(PARTICLE_THREADS)
fn gather_build(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= atomicLoad(&queue_info[1]) {
        return;
    }
    let g = queue[gid.x];
    let inst = g / PARTICLES;
    let home = home_cell(g);
    let list = gid.x * LAYER_LIST_WORDS;
    var n = 0u;
    var full = false;
    for (var oy = -1; oy <= 1; oy++) {
        for (var ox = -1; ox <= 1; ox++) {
            full = full || grid_count[cell_index(inst, wrap_cell(home + vec2<i32>(ox, oy)))] > HASH_CAPACITY;
        }
    }
    if full {
        let side = params[inst].hash_cell;
        for (var o = 0u; o < PARTICLES; o++) {
            let c = hash_cell(pos_in[inst * PARTICLES + o].xyz, side);
            if cells_adjacent(c, home) {
                n = list_candidate(g, list, n, o);
            }
        }
    } else {
        for (var oy = -1; oy <= 1; oy++) {
            for (var ox = -1; ox <= 1; ox++) {
                let cell = cell_index(inst, wrap_cell(home + vec2<i32>(ox, oy)));
                for (var s = 0u; s < grid_count[cell]; s++) {
                    n = list_candidate(g, list, n, grid_slot[cell * HASH_CAPACITY + s]);
                }
            }
        }
    }
    if n > LAYER_LIST_CAPACITY {
        grid_overflow[inst] = 1u;
    }
    layer_list[list] = min(n, LAYER_LIST_CAPACITY);
    gather_listed(gid.x, g);
}

// Lists particle `o` of g's cloth in the list at word `list` if it is a layer candidate of g
// (another layer, within a cell sideways), given `n` candidates so far; returns the new count.
// Past LAYER_LIST_CAPACITY it replaces the highest index listed if `o` is lower, so a full list
// holds the lowest indices, as the reference's sorted, truncated list does.
fn list_candidate(g: u32, list: u32, n: u32, o: u32) -> u32 {
    let inst = g / PARTICLES;
    let p = g % PARTICLES;
    let oi = i32(o % GRID_N);
    let oj = i32(o / GRID_N);
    if abs(oi - i32(p % GRID_N)) <= SELF_EXCLUDE && abs(oj - i32(p / GRID_N)) <= SELF_EXCLUDE {
        return n;
    }
    let d = pos_in[g].xy - pos_in[inst * PARTICLES + o].xy;
    if !(d.x * d.x + d.y * d.y < params[inst].layer_list_reach_sq) {
        return n;
    }
    if n < LAYER_LIST_CAPACITY {
        set_listed(list, n, o);
        return n + 1u;
    }
    var top = 0u;
    for (var s = 1u; s < LAYER_LIST_CAPACITY; s++) {
        if listed(list, s) > listed(list, top) {
            top = s;
        }
    }
    if o < listed(list, top) {
        set_listed(list, top, o);
    }
    return n + 1u;
}

// Entry s of the list at word `list`: two 16-bit indices a word after the count.
fn listed(list: u32, s: u32) -> u32 {
    return (layer_list[list + 1u + s / 2u] >> (16u * (s % 2u))) & 0xffffu;
}

fn set_listed(list: u32, s: u32, o: u32) {
    let w = list + 1u + s / 2u;
    let shift = 16u * (s % 2u);
    layer_list[w] = (layer_list[w] & ~(0xffffu << shift)) | (o << shift);
}

// Whether wrapped cells a and b are the same or neighbours (cpu::layer_lists' nine cells).
fn cells_adjacent(a: vec2<i32>, b: vec2<i32>) -> bool {
    let d = (a - b + vec2<i32>(i32(HASH_DIM))) % vec2<i32>(i32(HASH_DIM));
    let dim1 = i32(HASH_DIM) - 1;
    return (d.x <= 1 || d.x == dim1) && (d.y <= 1 || d.y == dim1);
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
        let o = base + listed(list, s);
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
