// Shared by every pipeline: the per-frame uniform and the output encoding.

struct Frame {
    // clip_from_world * point_in_world.
    clip_from_world: mat4x4<f32>,
    // xyz: unit vector towards the key light (world).
    light_direction: vec4<f32>,
    // width, height, 1 / width, 1 / height of the viewport (px).
    viewport: vec4<f32>,
    // x: 1 when the target is not sRGB and the shader must encode, 0 otherwise.
    options: vec4<f32>,
}

@group(0) @binding(0) var<uniform> frame: Frame;

fn linear_to_srgb(linear: vec3<f32>) -> vec3<f32> {
    let c = clamp(linear, vec3<f32>(0.0), vec3<f32>(1.0));
    let low = c * 12.92;
    let high = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(high, low, c <= vec3<f32>(0.0031308));
}

fn output_color(linear: vec3<f32>) -> vec4<f32> {
    if frame.options.x > 0.5 {
        return vec4<f32>(linear_to_srgb(linear), 1.0);
    }
    return vec4<f32>(linear, 1.0);
}

// Corner k (0..6) of a quad of two triangles: x in {0, 1} along it, y in {-1, 1} across.
fn quad_corner(k: u32) -> vec2<f32> {
    let along = f32((0x32u >> k) & 1u);
    let across = f32((0x2cu >> k) & 1u) * 2.0 - 1.0;
    return vec2<f32>(along, across);
}
