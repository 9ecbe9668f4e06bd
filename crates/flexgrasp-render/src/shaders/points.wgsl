// Round points of constant screen size, each an instance expanded to a quad.

struct PointInstance {
    @builtin(vertex_index) corner: u32,
    @location(0) position: vec3<f32>,
    @location(1) size_px: f32,
    @location(2) color: vec4<f32>,
}

struct PointVarying {
    @builtin(position) clip: vec4<f32>,
    @location(0) offset: vec2<f32>,
    @location(1) color: vec3<f32>,
}

// Pulls points towards the eye (in NDC depth per clip w) so that dots on a surface are not
// half buried in it.
const DEPTH_BIAS: f32 = 0.0002;

@vertex
fn vs_point(point: PointInstance) -> PointVarying {
    var out: PointVarying;
    let corner = quad_corner(point.corner);
    let offset = vec2<f32>(corner.x * 2.0 - 1.0, corner.y);
    out.offset = offset;
    out.color = point.color.rgb;
    let center = frame.clip_from_world * vec4<f32>(point.position, 1.0);
    if center.w <= 0.0 {
        out.clip = vec4<f32>(0.0, 0.0, -1.0, 1.0);
        return out;
    }
    let offset_ndc = offset * point.size_px * frame.viewport.zw;
    out.clip = center + vec4<f32>(offset_ndc * center.w, -DEPTH_BIAS * center.w, 0.0);
    return out;
}

@fragment
fn fs_point(in: PointVarying) -> @location(0) vec4<f32> {
    let radius = length(in.offset);
    if radius > 1.0 {
        discard;
    }
    // A dark rim keeps points visible on surfaces of their own colour.
    let rim = select(1.0, 0.25, radius > 0.72);
    return output_color(in.color * rim);
}
