// Layer-separation hash grid: one HASH_DIM × HASH_DIM wrapped grid of HASH_CAPACITY slots per cloth, rebuilt from
// the positions at the start of every `layer_grid_interval`-th layer pass (SimConfig::rebuilds_grid)
// and kept in between: a cell is wide enough that layers moving less than GRID_DRIFT between
// rebuilds are still found (cloth::HASH_CELL).

@group(0) @binding(0) var<uniform> step_u: StepUniform;
@group(0) @binding(1) var<storage, read> state: array<InstanceState>;
@group(0) @binding(2) var<storage, read> pos: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> grid_count: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read_write> grid_slot: array<u32>;
// Per cell, the rows (bit j) and the columns (bit i) of the grid particles in it: lets a particle
// whose neighbourhood holds only its own grid neighbours skip the layer gather (sim_solve.wgsl).
@group(0) @binding(5) var<storage, read_write> grid_span: array<atomic<u32>>;
// The cloths still running, packed: done cloths cost no invocations.
@group(0) @binding(6) var<storage, read> running: array<u32>;
// Per cloth, 1 once a cell of one of its grids had more particles than slots (read by
// sim_check.wgsl: every grid is checked, not only those a check happens to see).
@group(0) @binding(7) var<storage, read_write> grid_overflow: array<u32>;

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
    let cell = cell_index(g / PARTICLES, hash_cell(pos[g].xyz));
    atomicOr(&grid_span[2u * cell], 1u << (p / GRID_N));
    atomicOr(&grid_span[2u * cell + 1u], 1u << (p % GRID_N));
    let slot = atomicAdd(&grid_count[cell], 1u);
    if slot < HASH_CAPACITY {
        grid_slot[cell * HASH_CAPACITY + slot] = p;
    } else {
        grid_overflow[g / PARTICLES] = 1u;
    }
}
