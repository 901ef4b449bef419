// Draws cloths straight from the simulator's position buffer (one vertex per particle, fetched by
// index), each with its own look (`looks[instance_index]`: camera, colours, pattern, light), and
// the table under them. `LookGpu` and the grid constants are prepended from Rust.
//
// Entry points: vs_cloth (the particle grid's own triangles) with fs_flat (normals from
// screen-space derivatives: the paper's faceted look, kept bit for bit), or vs_surface (a
// Catmull–Rom patch through the particles, SUBDIVISION vertices a cell, with its own normals) with
// fs_smooth (lit, shadowed by the key light); vs_shadow draws that surface from the light into
// the shadow atlas; vs_table/fs_table for a lit, textured table; fs_aux_cloth/fs_aux_table for
// the depth, mask and flat-cloth coordinate images. SUBDIVISION and SHADOW_BIAS are prepended.

@group(0) @binding(0) var<storage, read> looks: array<LookGpu>;
@group(0) @binding(1) var<storage, read> positions: array<vec4<f32>>;
// Bound in the colour and aux passes only (the shadow pass writes it).
@group(0) @binding(2) var shadow_map: texture_depth_2d;
@group(0) @binding(3) var shadow_sampler: sampler_comparison;

struct ClothOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    // Flat-cloth coordinates, m from the bottom-left corner.
    @location(1) rest: vec2<f32>,
    @location(2) normal: vec3<f32>,
    // Distance along the optical axis, m (clip w of the perspective).
    @location(3) depth: f32,
    @location(4) @interpolate(flat) look: u32,
};

fn particle(base: u32, i: u32, j: u32) -> vec3<f32> {
    return positions[base + j * GRID_N + i].xyz;
}

@vertex
fn vs_cloth(@builtin(vertex_index) local: u32, @builtin(instance_index) look: u32) -> ClothOut {
    let base = looks[look].ids.x;
    let p = positions[base + local].xyz;
    let i = local % GRID_N;
    let j = local / GRID_N;
    // Central differences along the grid (one-sided at the edges): the surface normal there.
    let last = GRID_N - 1u;
    let du = particle(base, min(i + 1u, last), j) - particle(base, max(i, 1u) - 1u, j);
    let dv = particle(base, i, min(j + 1u, last)) - particle(base, i, max(j, 1u) - 1u);
    var out: ClothOut;
    out.clip = looks[look].view_proj * vec4<f32>(p, 1.0);
    out.world = p;
    out.rest = vec2<f32>(f32(i), f32(j)) * CELL;
    out.normal = cross(du, dv);
    out.depth = out.clip.w;
    out.look = look;
    return out;
}

// Catmull–Rom weights at t (0..1) for the points before, at, after and two after, and their
// derivatives: the spline passes through every particle.
fn cr_weights(t: f32) -> vec4<f32> {
    let t2 = t * t;
    let t3 = t2 * t;
    return vec4<f32>(-0.5 * t3 + t2 - 0.5 * t, 1.5 * t3 - 2.5 * t2 + 1.0, -1.5 * t3 + 2.0 * t2 + 0.5 * t, 0.5 * t3 - 0.5 * t2);
}

fn cr_slopes(t: f32) -> vec4<f32> {
    let t2 = t * t;
    return vec4<f32>(-1.5 * t2 + 2.0 * t - 0.5, 4.5 * t2 - 5.0 * t, -4.5 * t2 + 4.0 * t + 0.5, 1.5 * t2 - t);
}

struct SurfacePoint {
    p: vec3<f32>,
    n: vec3<f32>,
    // Grid coordinates (cells from the bottom-left corner).
    g: vec2<f32>,
};

// Vertex `v` of the refined grid of the cloth starting at particle `base`.
fn surface_point(base: u32, v: u32) -> SurfacePoint {
    let fine_n = (GRID_N - 1u) * SUBDIVISION + 1u;
    let fi = v % fine_n;
    let fj = v / fine_n;
    let i = min(fi / SUBDIVISION, GRID_N - 2u);
    let j = min(fj / SUBDIVISION, GRID_N - 2u);
    let tx = f32(fi - i * SUBDIVISION) / f32(SUBDIVISION);
    let ty = f32(fj - j * SUBDIVISION) / f32(SUBDIVISION);
    let wx = cr_weights(tx);
    let dx = cr_slopes(tx);
    let wy = cr_weights(ty);
    let dy = cr_slopes(ty);
    var p = vec3<f32>(0.0);
    var du = vec3<f32>(0.0);
    var dv = vec3<f32>(0.0);
    for (var b = 0u; b < 4u; b++) {
        let row = u32(clamp(i32(j + b) - 1, 0, i32(GRID_N) - 1));
        var across = vec3<f32>(0.0);
        var slope = vec3<f32>(0.0);
        for (var a = 0u; a < 4u; a++) {
            let col = u32(clamp(i32(i + a) - 1, 0, i32(GRID_N) - 1));
            let q = positions[base + row * GRID_N + col].xyz;
            across += wx[a] * q;
            slope += dx[a] * q;
        }
        p += wy[b] * across;
        du += wy[b] * slope;
        dv += dy[b] * across;
    }
    var out: SurfacePoint;
    out.p = p;
    out.n = cross(du, dv);
    out.g = vec2<f32>(f32(i) + tx, f32(j) + ty);
    return out;
}

@vertex
fn vs_surface(@builtin(vertex_index) v: u32, @builtin(instance_index) look: u32) -> ClothOut {
    let s = surface_point(looks[look].ids.x, v);
    var out: ClothOut;
    out.clip = looks[look].view_proj * vec4<f32>(s.p, 1.0);
    out.world = s.p;
    out.rest = s.g * CELL;
    out.normal = s.n;
    out.depth = out.clip.w;
    out.look = look;
    return out;
}

@vertex
fn vs_shadow(@builtin(vertex_index) v: u32, @builtin(instance_index) look: u32) -> @builtin(position) vec4<f32> {
    return looks[look].light_view_proj * vec4<f32>(surface_point(looks[look].ids.x, v).p, 1.0);
}

// How much of the key light reaches `world` (0..1): 3×3 filtered taps of this cloth's tile of the
// shadow atlas (tile `ids.z` of `ids.w` a row; no shadows when `ids.w` is 0).
fn light_visibility(look: LookGpu, world: vec3<f32>) -> f32 {
    if look.ids.w == 0u {
        return 1.0;
    }
    let lp = look.light_view_proj * vec4<f32>(world, 1.0);
    let uv = vec2<f32>(0.5 + 0.5 * lp.x, 0.5 - 0.5 * lp.y);
    if any(uv < vec2<f32>(0.0)) || any(uv > vec2<f32>(1.0)) {
        return 1.0;
    }
    let per = f32(look.ids.w);
    let side = f32(textureDimensions(shadow_map).x) / per;
    let tile = vec2<f32>(f32(look.ids.z % look.ids.w), f32(look.ids.z / look.ids.w));
    var lit = 0.0;
    for (var dy = -1; dy <= 1; dy++) {
        for (var dx = -1; dx <= 1; dx++) {
            let q = clamp(uv * side + vec2<f32>(f32(dx), f32(dy)), vec2<f32>(0.5), vec2<f32>(side - 0.5));
            lit += textureSampleCompareLevel(shadow_map, shadow_sampler, (tile * side + q) / (per * side), lp.z - SHADOW_BIAS);
        }
    }
    return lit / 9.0;
}

fn hash2(c: vec2<i32>) -> f32 {
    var x = bitcast<u32>(c.x) * 747796405u + bitcast<u32>(c.y) * 2891336453u;
    x = ((x >> ((x >> 28u) + 4u)) ^ x) * 277803737u;
    x = (x >> 22u) ^ x;
    return f32(x >> 8u) * (1.0 / 16777216.0);
}

// Smooth value noise in 0..1 with unit lattice.
fn value_noise(q: vec2<f32>) -> f32 {
    let c = vec2<i32>(floor(q));
    let f = fract(q);
    let s = f * f * (3.0 - 2.0 * f);
    let a = mix(hash2(c), hash2(c + vec2<i32>(1, 0)), s.x);
    let b = mix(hash2(c + vec2<i32>(0, 1)), hash2(c + vec2<i32>(1, 1)), s.x);
    return mix(a, b, s.y);
}

// A band of `width` (share of the period) around each integer of `t`, softened over `w`.
fn band(t: f32, width: f32, w: f32) -> f32 {
    let d = abs(fract(t + 0.5) - 0.5);
    return 1.0 - smoothstep(0.5 * width - w, 0.5 * width + w, d);
}

// How much of the pattern colour shows at flat-cloth point `rest` (m).
fn pattern_weight(look: LookGpu, rest: vec2<f32>) -> f32 {
    let period = look.pattern_colour.w;
    let cs = look.pattern.xy;
    let q = vec2<f32>(cs.x * rest.x + cs.y * rest.y, -cs.y * rest.x + cs.x * rest.y) / period;
    let w = 0.06;
    switch look.ids.y {
        case 1u: { return band(q.x, 0.5, w); }
        case 2u: { return abs(band(q.x, 0.5, w) - band(q.y, 0.5, w)); }
        case 3u: { return 1.0 - smoothstep(0.28 - w, 0.28 + w, length(fract(q) - 0.5)); }
        case 4u: { return clamp(0.6 * band(q.x, 0.3, w) + 0.6 * band(q.y, 0.3, w) + 0.4 * band(4.0 * q.x, 0.2, w), 0.0, 1.0); }
        case 5u: { return smoothstep(0.3, 0.7, value_noise(4.0 * q)); }
        default: { return 0.0; }
    }
}

fn albedo(in: ClothOut) -> vec3<f32> {
    let look = looks[in.look];
    if look.ids.y == 0u {
        return look.cloth.rgb;
    }
    return mix(look.cloth.rgb, look.pattern_colour.rgb, pattern_weight(look, in.rest));
}

@fragment
fn fs_flat(in: ClothOut) -> @location(0) vec4<f32> {
    let look = looks[in.look];
    let n = normalize(cross(dpdx(in.world), dpdy(in.world)));
    // Both sides of the cloth: a folded-over flap shows its back, lit the same way.
    let lambert = abs(dot(n, look.light.xyz));
    let shade = (look.light.w + (1.0 - look.light.w) * lambert) * (1.0 + look.cloth.w * in.world.z);
    return vec4<f32>(albedo(in) * shade, 1.0);
}

@fragment
fn fs_smooth(in: ClothOut) -> @location(0) vec4<f32> {
    let look = looks[in.look];
    let n = normalize(in.normal);
    let lambert = abs(dot(n, look.light.xyz));
    // A little wrap-around: woven fabric scatters light past the terminator.
    let lit = (lambert + 0.15) / 1.15 * light_visibility(look, in.world);
    let shade = (look.light.w + (1.0 - look.light.w) * lit) * (1.0 + look.cloth.w * in.world.z);
    return vec4<f32>(albedo(in) * shade, 1.0);
}

@fragment
fn fs_aux_cloth(in: ClothOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.depth, in.rest / (CELL * f32(GRID_N - 1u)), 1.0);
}

struct TableOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec2<f32>,
    @location(1) depth: f32,
    @location(2) @interpolate(flat) look: u32,
};

// A 1.2 m square at z = 0, two triangles: wider than any camera sees.
@vertex
fn vs_table(@builtin(vertex_index) v: u32, @builtin(instance_index) look: u32) -> TableOut {
    var corners = array<vec2<f32>, 6>(vec2(-1.0, -1.0), vec2(1.0, -1.0), vec2(1.0, 1.0), vec2(-1.0, -1.0), vec2(1.0, 1.0), vec2(-1.0, 1.0));
    let xy = 0.6 * corners[v];
    var out: TableOut;
    out.clip = looks[look].view_proj * vec4<f32>(xy, 0.0, 1.0);
    out.world = xy;
    out.depth = out.clip.w;
    out.look = look;
    return out;
}

@fragment
fn fs_table(in: TableOut) -> @location(0) vec4<f32> {
    let look = looks[in.look];
    // Grain at 4 mm and blotches at 3 cm.
    let grain = 0.6 * value_noise(in.world / 0.004) + 0.4 * value_noise(in.world / 0.03);
    let tex = 1.0 + look.table.w * (grain - 0.5) * 2.0;
    let key = max(look.light.z, 0.0) * light_visibility(look, vec3<f32>(in.world, 0.0));
    let lit = look.light.w + (1.0 - look.light.w) * key;
    return vec4<f32>(look.table.rgb * tex * lit, 1.0);
}

@fragment
fn fs_aux_table(in: TableOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.depth, 0.0, 0.0, 0.0);
}
