// Draws cloths straight from the simulator's position buffer (one vertex per particle, fetched by
// index), each with its own look (camera, colours, pattern, light).
// `LookGpu` and the grid constants are prepended from Rust.
//
// Entry points (each draw one cloth, its look at the draw's uniform offset): vs_cloth (the particle grid's own triangles) with fs_flat (normals from
// screen-space derivatives: the paper's faceted look, kept bit for bit), or vs_surface (a
// Catmull–Rom patch through the particles, SUBDIVISION vertices a cell, with its own normals) with
// fs_smooth (lit, shadowed by the key light); vs_shadow draws the particle grid from the light
// into the shadow atlas; fs_aux_cloth for the depth, mask and flat-cloth coordinate images. The table
// is the clear colour, or laid under the cloth on the CPU (`Look::table_at`). SUBDIVISION and
// SHADOW_BIAS are prepended.

// Pipeline constants: each pattern and the shadow switch get their own pipeline, so a pixel runs
// only its pattern's code (llvmpipe executes every branch of a shader, taken or not).
override PATTERN: u32 = 0u;
override SHADOWS: bool = false;

// This cloth's look: one record per cloth, picked by the draw's dynamic offset (a uniform, so
// every stage reads it once for all its lanes).
@group(0) @binding(0) var<uniform> look: LookGpu;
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
    // Where the key light's shadow map sees this point (its clip space: orthographic, so exact
    // when interpolated).
    @location(4) shadow: vec3<f32>,
};

fn particle(base: u32, i: u32, j: u32) -> vec3<f32> {
    return positions[base + j * GRID_N + i].xyz;
}

@vertex
fn vs_cloth(@builtin(vertex_index) local: u32) -> ClothOut {
    let base = look.ids.x;
    let p = positions[base + local].xyz;
    let i = local % GRID_N;
    let j = local / GRID_N;
    // Central differences along the grid (one-sided at the edges): the surface normal there.
    let last = GRID_N - 1u;
    let du = particle(base, min(i + 1u, last), j) - particle(base, max(i, 1u) - 1u, j);
    let dv = particle(base, i, min(j + 1u, last)) - particle(base, i, max(j, 1u) - 1u);
    var out: ClothOut;
    out.clip = look.view_proj * vec4<f32>(p, 1.0);
    out.world = p;
    out.rest = vec2<f32>(f32(i), f32(j)) * look.cloth_size.xy;
    out.normal = cross(du, dv);
    out.depth = out.clip.w;
    out.shadow = (look.light_view_proj * vec4<f32>(p, 1.0)).xyz;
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
fn vs_surface(@builtin(vertex_index) v: u32) -> ClothOut {
    let s = surface_point(look.ids.x, v);
    var out: ClothOut;
    out.clip = look.view_proj * vec4<f32>(s.p, 1.0);
    out.world = s.p;
    out.rest = s.g * look.cloth_size.xy;
    out.normal = s.n;
    out.depth = out.clip.w;
    out.shadow = (look.light_view_proj * vec4<f32>(s.p, 1.0)).xyz;
    return out;
}

@vertex
fn vs_shadow(@builtin(vertex_index) local: u32) -> @builtin(position) vec4<f32> {
    return look.light_view_proj * vec4<f32>(positions[look.ids.x + local].xyz, 1.0);
}

// How much of the key light reaches `world` (0..1): the four texels of this cloth's tile of the
// shadow atlas around it, each compared and bilinearly blended (tile `ids.z` of `ids.w` a row).
// Texel loads rather than a comparison sampler: llvmpipe samples far slower than it loads.
fn light_visibility(in: ClothOut) -> f32 {
    if !SHADOWS || look.ids.w == 0u {
        return 1.0;
    }
    let lp = in.shadow;
    let uv = vec2<f32>(0.5 + 0.5 * lp.x, 0.5 - 0.5 * lp.y);
    if any(uv < vec2<f32>(0.0)) || any(uv > vec2<f32>(1.0)) {
        return 1.0;
    }
    let side = i32(textureDimensions(shadow_map).x / look.ids.w);
    let origin = vec2<i32>(i32(look.ids.z % look.ids.w), i32(look.ids.z / look.ids.w)) * side;
    let q = clamp(uv * f32(side) - 0.5, vec2<f32>(0.0), vec2<f32>(f32(side) - 1.001));
    let t = vec2<i32>(floor(q));
    let f = q - floor(q);
    let z = lp.z - SHADOW_BIAS;
    let lit = vec4<f32>(
        select(0.0, 1.0, z <= textureLoad(shadow_map, origin + t, 0)),
        select(0.0, 1.0, z <= textureLoad(shadow_map, origin + t + vec2<i32>(1, 0), 0)),
        select(0.0, 1.0, z <= textureLoad(shadow_map, origin + t + vec2<i32>(0, 1), 0)),
        select(0.0, 1.0, z <= textureLoad(shadow_map, origin + t + vec2<i32>(1, 1), 0)),
    );
    return mix(mix(lit.x, lit.y, f.x), mix(lit.z, lit.w, f.x), f.y);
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
fn pattern_weight(in: ClothOut) -> f32 {
    let rest = in.rest;
    let period = look.pattern_colour.w;
    let cs = look.pattern.xy;
    let q = vec2<f32>(cs.x * rest.x + cs.y * rest.y, -cs.y * rest.x + cs.x * rest.y) / period;
    let w = 0.06;
    switch PATTERN {
        case 1u: { return band(q.x, 0.5, w); }
        case 2u: { return abs(band(q.x, 0.5, w) - band(q.y, 0.5, w)); }
        case 3u: { return 1.0 - smoothstep(0.28 - w, 0.28 + w, length(fract(q) - 0.5)); }
        case 4u: { return clamp(0.6 * band(q.x, 0.3, w) + 0.6 * band(q.y, 0.3, w) + 0.4 * band(4.0 * q.x, 0.2, w), 0.0, 1.0); }
        case 5u: { return smoothstep(0.3, 0.7, value_noise(4.0 * q)); }
        default: { return 0.0; }
    }
}

fn albedo(in: ClothOut) -> vec3<f32> {
    if PATTERN == 0u {
        return look.cloth.rgb;
    }
    return mix(look.cloth.rgb, look.pattern_colour.rgb, pattern_weight(in));
}

@fragment
fn fs_flat(in: ClothOut) -> @location(0) vec4<f32> {
    let n = normalize(cross(dpdx(in.world), dpdy(in.world)));
    // Both sides of the cloth: a folded-over flap shows its back, lit the same way.
    let lambert = abs(dot(n, look.light.xyz));
    let shade = (look.light.w + (1.0 - look.light.w) * lambert) * (1.0 + look.cloth.w * in.world.z);
    return vec4<f32>(albedo(in) * shade, 1.0);
}

@fragment
fn fs_smooth(in: ClothOut) -> @location(0) vec4<f32> {
    let n = normalize(in.normal);
    let lambert = abs(dot(n, look.light.xyz));
    // A little wrap-around: woven fabric scatters light past the terminator.
    let lit = (lambert + 0.15) / 1.15 * light_visibility(in);
    let shade = (look.light.w + (1.0 - look.light.w) * lit) * (1.0 + look.cloth.w * in.world.z);
    return vec4<f32>(albedo(in) * shade, 1.0);
}

@fragment
fn fs_aux_cloth(in: ClothOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.depth, in.rest / look.cloth_size.zw, 1.0);
}
