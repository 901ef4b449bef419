// Draws cloths straight from the simulator's position buffer (one vertex per particle), lit from
// a fixed direction with normals from screen-space derivatives, both sides alike.

struct Frame {
    view_proj: mat4x4<f32>,
    // xyz: direction towards the light; w: ambient share.
    light: vec4<f32>,
    // rgb: cloth colour; w: brightening per metre of height, so a flap lying on the cloth stands
    // out from the layer below even where both face the light alike.
    cloth_colour: vec4<f32>,
};

@group(0) @binding(0) var<uniform> frame: Frame;

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
};

@vertex
fn vs_main(@location(0) position: vec4<f32>) -> VertexOut {
    var out: VertexOut;
    out.clip = frame.view_proj * vec4<f32>(position.xyz, 1.0);
    out.world = position.xyz;
    return out;
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    let n = normalize(cross(dpdx(in.world), dpdy(in.world)));
    // Both sides of the cloth: a folded-over flap shows its back, lit the same way.
    let lambert = abs(dot(n, frame.light.xyz));
    let shade = (frame.light.w + (1.0 - frame.light.w) * lambert) * (1.0 + frame.cloth_colour.w * in.world.z);
    return vec4<f32>(frame.cloth_colour.rgb * shade, 1.0);
}
