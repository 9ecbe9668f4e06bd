// Flat-shaded triangle meshes: per-face normal and colour duplicated on each corner.

struct Draw {
    world_from_mesh: mat4x4<f32>,
    // The inverse transpose of world_from_mesh, for normals.
    world_from_mesh_normal: mat4x4<f32>,
    tint: vec4<f32>,
}

@group(1) @binding(0) var<uniform> draw: Draw;

struct MeshVertex {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    // rgb: linear colour; a: highlight (0 or 1).
    @location(2) color: vec4<f32>,
}

struct MeshVarying {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal_world: vec3<f32>,
    @location(1) color: vec4<f32>,
}

@vertex
fn vs_mesh(vertex: MeshVertex) -> MeshVarying {
    var out: MeshVarying;
    let world = draw.world_from_mesh * vec4<f32>(vertex.position, 1.0);
    out.clip = frame.clip_from_world * world;
    out.normal_world = (draw.world_from_mesh_normal * vec4<f32>(vertex.normal, 0.0)).xyz;
    out.color = vertex.color;
    return out;
}

const HIGHLIGHT_COLOR: vec3<f32> = vec3<f32>(1.0, 0.8, 0.1);

@fragment
fn fs_mesh(in: MeshVarying, @builtin(front_facing) front_facing: bool) -> @location(0) vec4<f32> {
    var normal = normalize(in.normal_world);
    // Open meshes show their inside: light it as seen.
    if !front_facing {
        normal = -normal;
    }
    let base = in.color.rgb * draw.tint.rgb;
    let key = max(dot(normal, frame.light_direction.xyz), 0.0);
    // Hemisphere ambient: faces looking up get more sky than those looking down.
    let ambient = mix(0.1, 0.26, 0.5 + 0.5 * normal.z);
    let lit = base * (ambient + 0.7 * key);
    let shaded = mix(lit, HIGHLIGHT_COLOR * (0.5 + 0.5 * key), 0.6 * in.color.a);
    return output_color(shaded);
}
