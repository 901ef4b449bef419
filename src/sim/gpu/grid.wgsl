// Layer-separation hash grid: one HASH_DIM × HASH_DIM wrapped grid of HASH_CAPACITY slots per cloth, rebuilt from
// the positions at the start of every `layer_grid_interval`-th layer pass (SimConfig::rebuilds_grid)
// and kept in between: a cell is wide enough that layers moving less than GRID_DRIFT between
// rebuilds are still found (sim::model::hash_cell, a cloth's InstanceParams::hash_cell).

@compute @workgroup_size(PARTICLE_THREADS)
fn clear(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= step_u.running * HASH_CELLS {
        return;
    }
    let cell = running[gid.x / HASH_CELLS] * HASH_CELLS + gid.x % HASH_CELLS;
    atomicStore(&grid_count[cell], 0u);
    atomicStore(&grid_span[2u * cell], 0u);
    atomicStore(&grid_span[2u * cell + 1u], 0u);
}

@compute @workgroup_size(PARTICLE_THREADS)
fn insert(@builtin(global_invocation_id) gid: vec3<u32>) {
    let g = running_particle(gid.x);
    if g == NO_PARTICLE {
        return;
    }
    let p = g % PARTICLES;
    let cell = cell_index(g / PARTICLES, hash_cell(pos[g].xyz, params[g / PARTICLES].hash_cell));
    atomicOr(&grid_span[2u * cell], 1u << (p / GRID_N));
    atomicOr(&grid_span[2u * cell + 1u], 1u << (p % GRID_N));
    let slot = atomicAdd(&grid_count[cell], 1u);
    if slot < HASH_CAPACITY {
        grid_slot[cell * HASH_CAPACITY + slot] = p;
    } else {
        grid_overflow[g / PARTICLES] = 1u;
    }
}
