// Line segments of constant screen width, each an instance expanded to a quad.

struct LineInstance {
    @builtin(vertex_index) corner: u32,
    @location(0) start: vec3<f32>,
    @location(1) end: vec3<f32>,
    @location(2) width_px: f32,
    @location(3) color: vec4<f32>,
}

struct LineVarying {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec3<f32>,
}

@vertex
fn vs_line(line: LineInstance) -> LineVarying {
    var out: LineVarying;
    out.color = line.color.rgb;
    var a = frame.clip_from_world * vec4<f32>(line.start, 1.0);
    var b = frame.clip_from_world * vec4<f32>(line.end, 1.0);
    // Clip against the near plane (z = 0 in clip space) so that ends behind the eye do not flip.
    if a.z < 0.0 && b.z < 0.0 {
        out.clip = vec4<f32>(0.0, 0.0, -1.0, 1.0);
        return out;
    }
    if a.z < 0.0 {
        a = mix(a, b, a.z / (a.z - b.z));
    } else if b.z < 0.0 {
        b = mix(b, a, b.z / (b.z - a.z));
    }
    let along_px = (b.xy / b.w - a.xy / a.w) * frame.viewport.xy * 0.5;
    let length_px = length(along_px);
    var direction = vec2<f32>(1.0, 0.0);
    if length_px > 1e-6 {
        direction = along_px / length_px;
    }
    let across = vec2<f32>(-direction.y, direction.x);
    let corner = quad_corner(line.corner);
    let end = mix(a, b, corner.x);
    // Half the width in pixels is width / 2 * (2 / size) in NDC.
    let offset_ndc = across * corner.y * line.width_px * frame.viewport.zw;
    out.clip = end + vec4<f32>(offset_ndc * end.w, 0.0, 0.0);
    return out;
}

@fragment
fn fs_line(in: LineVarying) -> @location(0) vec4<f32> {
    return output_color(in.color);
}
