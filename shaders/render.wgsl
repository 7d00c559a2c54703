// render.wgsl: irv-render's scene, object and debug-view passes. Compiled after
// irv_sample.wgsl (the same module: group 0 is the volume).
//
// Group 1: the frame (camera, interpolation mode, exposure, sun). Group 2: one draw —
// its uniforms and its geometry in storage buffers read by vertex_index / instance_index
// (no vertex buffers, so every pass shares one layout). Group 3: the sun's shadow map,
// which a depth-only pass of vs_mesh under the sun's projection renders first.
//
// Two colour targets: 0 is the displayed image (tone-mapped, the target's sRGB encoding
// applied by the hardware), 1 the linear radiance before exposure with the draw's id in
// alpha (0 for the static scene), which tests and `irv render --stats` read back.

struct Frame {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    // x: interpolation mode, y: unused.
    mode: vec4<u32>,
    // x: exposure, y: surface bias (m), z: scale of the scene's brightness (1 in the
    // lit view, lower under debug overlays), w: 1 to clamp instead of the tone curve.
    params: vec4<f32>,
    // The sun the renderer draws itself (irv_render::Sun): its shadow map's projection,
    // the unit direction towards it (w: 1 when there is a sun), its illuminance (w: one
    // shadow-map texel in metres).
    sun_view_proj: mat4x4<f32>,
    sun_to: vec4<f32>,
    sun_light: vec4<f32>,
}

struct Vertex {
    position: vec4<f32>,
    normal: vec4<f32>,
    albedo: vec4<f32>,
    emission: vec4<f32>,
}

// Shading kinds of a draw.
const SHADE_VOLUME_PER_PIXEL: u32 = 0u;
const SHADE_OBJECT_PER_VERTEX: u32 = 1u;
const SHADE_UNLIT: u32 = 2u;
const SHADE_PROBE_IRRADIANCE: u32 = 3u;
const SHADE_PROBE_FLAGS: u32 = 4u;
const SHADE_OBJECT_PRT: u32 = 5u;

struct Draw {
    // xyz: translation, w: uniform scale.
    model: vec4<f32>,
    // x: shading kind, y: id written to target 1, zw: unused.
    kind: vec4<u32>,
    // Orientation, a unit quaternion (x, y, z, w): object to world.
    rotation: vec4<f32>,
    // The box this draw's volume lights, [min, max) in xyz (irv_render::Tile): a scene or
    // per-pixel fragment whose shading point lies outside it is another tile's.
    clip_min: vec4<f32>,
    clip_max: vec4<f32>,
    // ObjectConstants (29) for SHADE_OBJECT_PER_VERTEX, PrtConstants (37) for
    // SHADE_OBJECT_PRT.
    k: array<vec4<f32>, 37>,
}

@group(1) @binding(0) var<uniform> frame: Frame;
@group(2) @binding(0) var<uniform> draw: Draw;
@group(2) @binding(1) var<storage, read> vertices: array<Vertex>;
// Probe instances: two vec4 each, (position, radius) and (sample index, flags, 0, 0)
// as bit patterns. Lines: (position, 1) and (linear colour, 1) per vertex. PRT objects:
// the L2 transfer vector per vertex, 7 vec4 (27 floats, RGB per coefficient, then 0).
@group(2) @binding(2) var<storage, read> instances: array<vec4<f32>>;
@group(3) @binding(0) var shadow_map: texture_depth_2d;
@group(3) @binding(1) var shadow_sampler: sampler_comparison;

// Irradiance from the sun on a surface at p of unit normal n, shadowed by the shadow
// map (3 x 3 comparisons, each filtered), looked up a texel and a half off the surface.
fn sun_irradiance(p: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    if frame.sun_to.w < 0.5 {
        return vec3<f32>(0.0);
    }
    let c = dot(n, frame.sun_to.xyz);
    if c <= 0.0 {
        return vec3<f32>(0.0);
    }
    let q = frame.sun_view_proj * vec4<f32>(p + n * (1.5 * frame.sun_light.w), 1.0);
    let ndc = q.xyz / q.w;
    let uv = ndc.xy * vec2<f32>(0.5, -0.5) + vec2<f32>(0.5);
    let texel = 1.0 / vec2<f32>(textureDimensions(shadow_map));
    var lit = 0.0;
    for (var y = -1; y <= 1; y += 1) {
        for (var x = -1; x <= 1; x += 1) {
            lit += textureSampleCompareLevel(
                shadow_map, shadow_sampler, uv + vec2<f32>(f32(x), f32(y)) * texel, ndc.z);
        }
    }
    return frame.sun_light.xyz * (c * lit / 9.0);
}

struct Varyings {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) albedo: vec3<f32>,
    @location(3) emission: vec3<f32>,
    // Per-vertex irradiance (objects) or a flat colour (probes, lines).
    @location(4) vertex_colour: vec3<f32>,
    @location(5) @interpolate(flat) sample: u32,
}

struct Targets {
    @location(0) display: vec4<f32>,
    @location(1) linear: vec4<f32>,
}

// Narkowicz's fit of the ACES filmic curve: highlights roll off instead of clipping.
fn tonemap(x: vec3<f32>) -> vec3<f32> {
    let a = 2.51;
    let b = 0.03;
    let c = 2.43;
    let d = 0.59;
    let e = 0.14;
    return clamp((x * (a * x + b)) / (x * (c * x + d) + e), vec3<f32>(0.0), vec3<f32>(1.0));
}

fn in_clip(p: vec3<f32>) -> bool {
    return all(p >= draw.clip_min.xyz) && all(p < draw.clip_max.xyz);
}

fn out_radiance(radiance: vec3<f32>, scale: f32) -> Targets {
    var t: Targets;
    let exposed = radiance * frame.params.x * scale;
    if frame.params.w > 0.5 {
        t.display = vec4<f32>(clamp(exposed, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
    } else {
        t.display = vec4<f32>(tonemap(exposed), 1.0);
    }
    t.linear = vec4<f32>(radiance, f32(draw.kind.y));
    return t;
}

// Rotates v by the unit quaternion q.
fn quat_rotate(q: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    let t = 2.0 * cross(q.xyz, v);
    return v + q.w * t + cross(q.xyz, t);
}

// Outgoing radiance of PRT vertex i at object-space position v: its transfer vector
// dotted with the object-space lighting, extrapolated by the gradient when w = 1
// (irv_runtime::PrtConstants: sh 0..9, gradient 9..36, centre 36).
fn prt_radiance(i: u32, v: vec3<f32>) -> vec3<f32> {
    let d = (v - draw.k[36].xyz) * draw.k[36].w;
    var out = vec3<f32>(0.0);
    for (var c = 0u; c < 9u; c += 1u) {
        let l = draw.k[c].xyz + d.x * draw.k[9u + c].xyz + d.y * draw.k[18u + c].xyz
            + d.z * draw.k[27u + c].xyz;
        let f = 3u * c;
        let t = vec3<f32>(
            instances[7u * i + f / 4u][f % 4u],
            instances[7u * i + (f + 1u) / 4u][(f + 1u) % 4u],
            instances[7u * i + (f + 2u) / 4u][(f + 2u) % 4u],
        );
        out += t * l;
    }
    return out;
}

@vertex
fn vs_mesh(@builtin(vertex_index) i: u32) -> Varyings {
    let v = vertices[i];
    var o: Varyings;
    o.world = quat_rotate(draw.rotation, v.position.xyz) * draw.model.w + draw.model.xyz;
    o.normal = quat_rotate(draw.rotation, v.normal.xyz);
    o.albedo = v.albedo.xyz;
    o.emission = v.emission.xyz;
    o.clip = frame.view_proj * vec4<f32>(o.world, 1.0);
    o.vertex_colour = vec3<f32>(0.0);
    o.sample = 0u;
    if draw.kind.x == SHADE_OBJECT_PER_VERTEX {
        // The talk's demo: constants interpolated at the centroid on the CPU, one Taylor
        // step to this vertex here.
        var k: array<vec4<f32>, 29>;
        for (var j = 0u; j < 29u; j += 1u) {
            k[j] = draw.k[j];
        }
        o.vertex_colour = max(irv_object_irradiance(k, o.world, o.normal), vec3<f32>(0.0));
    } else if draw.kind.x == SHADE_OBJECT_PRT {
        // Outgoing radiance, albedo included (the transfer holds it).
        o.vertex_colour = max(prt_radiance(i, v.position.xyz), vec3<f32>(0.0));
    } else if draw.kind.x == SHADE_UNLIT {
        o.vertex_colour = v.albedo.xyz;
    }
    return o;
}

@fragment
fn fs_mesh(in: Varyings) -> Targets {
    if draw.kind.x == SHADE_UNLIT {
        if !in_clip(in.world) {
            discard;
        }
        var t: Targets;
        t.display = vec4<f32>(in.vertex_colour, 1.0);
        t.linear = vec4<f32>(in.vertex_colour, f32(draw.kind.y));
        return t;
    }
    var n = normalize(in.normal);
    // Two-sided: the scenes are seen from inside rooms as well as outside.
    if dot(n, frame.eye.xyz - in.world) < 0.0 {
        n = -n;
    }
    if draw.kind.x == SHADE_OBJECT_PRT {
        let sun = in.albedo * sun_irradiance(in.world, n) / 3.14159265358979;
        return out_radiance(in.vertex_colour + sun + in.emission, 1.0);
    }
    var e: vec3<f32>;
    if draw.kind.x == SHADE_OBJECT_PER_VERTEX {
        e = in.vertex_colour;
    } else {
        // Lifted off the surface so that samples behind it do not leak through.
        let p = in.world + n * frame.params.y;
        if !in_clip(p) {
            discard;
        }
        e = max(irv_irradiance(p, n, frame.mode.x), vec3<f32>(0.0));
    }
    e += sun_irradiance(in.world, n);
    let radiance = in.albedo * e / 3.14159265358979 + in.emission;
    return out_radiance(radiance, select(frame.params.z, 1.0, draw.kind.y != 0u));
}

// The L2 radiance SH stored at sample `s` (its own value, no interpolation).
fn probe_sh(s: u32) -> array<vec3<f32>, 9> {
    var sh: array<vec3<f32>, 9>;
    let nb = irv_header.bands * irv_header.bands;
    let base = s * 3u * nb;
    for (var i = 0u; i < min(nb, 9u); i += 1u) {
        let k = base + 3u * i;
        sh[i] = vec3<f32>(irv_coefficients[k], irv_coefficients[k + 1u], irv_coefficients[k + 2u]);
    }
    return sh;
}

@vertex
fn vs_probe(@builtin(vertex_index) i: u32, @builtin(instance_index) j: u32) -> Varyings {
    let v = vertices[i];
    let at = instances[2u * j];
    let info = bitcast<vec4<u32>>(instances[2u * j + 1u]);
    var o: Varyings;
    o.world = v.position.xyz * at.w + at.xyz;
    o.normal = v.normal.xyz;
    o.albedo = vec3<f32>(0.8);
    o.emission = vec3<f32>(0.0);
    o.clip = frame.view_proj * vec4<f32>(o.world, 1.0);
    o.sample = info.x;
    let flags = info.y;
    // Validity colours (linear): red = invalid, magenta = unreachable, yellow =
    // relocated, cyan = dilated, grey-green = valid.
    var c = vec3<f32>(0.25, 0.45, 0.25);
    if (flags & 1u) == 0u {
        c = vec3<f32>(0.9, 0.02, 0.02);
    } else if (flags & 16u) != 0u {
        c = vec3<f32>(0.8, 0.05, 0.8);
    } else if (flags & 2u) != 0u {
        c = vec3<f32>(0.9, 0.7, 0.02);
    } else if (flags & 4u) != 0u {
        c = vec3<f32>(0.02, 0.6, 0.9);
    }
    o.vertex_colour = c;
    return o;
}

@fragment
fn fs_probe(in: Varyings) -> Targets {
    if draw.kind.x == SHADE_PROBE_FLAGS {
        // A little shape from the normal so that spheres read as spheres.
        let shade = 0.6 + 0.4 * max(dot(normalize(in.normal), normalize(frame.eye.xyz - in.world)), 0.0);
        var t: Targets;
        t.display = vec4<f32>(in.vertex_colour * shade, 1.0);
        t.linear = vec4<f32>(in.vertex_colour, f32(draw.kind.y));
        return t;
    }
    let e = max(irv_sh_irradiance(probe_sh(in.sample), normalize(in.normal)), vec3<f32>(0.0));
    return out_radiance(in.albedo * e / 3.14159265358979, 1.0);
}

@vertex
fn vs_line(@builtin(vertex_index) i: u32) -> Varyings {
    var o: Varyings;
    o.world = instances[2u * i].xyz;
    o.vertex_colour = instances[2u * i + 1u].xyz;
    o.clip = frame.view_proj * vec4<f32>(o.world, 1.0);
    // Drawn slightly towards the camera so that lines on surfaces stay visible.
    o.clip.z = o.clip.z - 2e-4 * o.clip.w;
    o.normal = vec3<f32>(0.0, 1.0, 0.0);
    o.albedo = vec3<f32>(0.0);
    o.emission = vec3<f32>(0.0);
    o.sample = 0u;
    return o;
}

@fragment
fn fs_line(in: Varyings) -> Targets {
    var t: Targets;
    t.display = vec4<f32>(in.vertex_colour, 1.0);
    t.linear = vec4<f32>(in.vertex_colour, f32(draw.kind.y));
    return t;
}
