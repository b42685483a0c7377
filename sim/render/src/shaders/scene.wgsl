// Scene shader for roboloop-render: one pass writes colour, labels and metric depth.
//
// Everything is in the camera frame (OpenCV axes: +x right, +y down, +z forward); the CPU
// folds camera_from_world * world_from_mesh * scale into three rows per instance, so large
// world coordinates lose no precision here. Outputs:
//   location 0 (Rgba8Unorm): shaded colour, Lambert + ambient + Blinn-Phong.
//   location 1 (R32Uint):    class_id | instance_id << 8.
//   location 2 (R32Uint):    bits of the f32 camera-frame z in metres (R32Float is not
//                            renderable on GL/llvmpipe).
// Textures are procedural, from the mesh-local position times scale (metres), hashed with
// integer arithmetic so every run gives the same bytes. The texture is a pipeline constant
// (TEXTURE_KIND), one pipeline per kind: a per-fragment switch would cost every case on
// llvmpipe, which runs both sides of a branch under a mask. So is the number of lights
// (LIGHT_COUNT): a loop with a constant trip count is unrolled, where a count read from
// the uniform block made llvmpipe run a masked loop with indexed uniform loads (measured:
// 0.88 vs 0.67 ms per 160x120 frame of the sample scene, which has two lights).

const MAX_LIGHTS: u32 = 4u;
const PI: f32 = 3.14159265;

// Which procedural texture this pipeline draws (a TEX_* value).
override TEXTURE_KIND: u32 = 0u;
// How many of `globals.lights` this pipeline adds up (the CPU keeps it <= MAX_LIGHTS).
override LIGHT_COUNT: u32 = 1u;

const TEX_PLAIN: u32 = 0u;
const TEX_CHECKERBOARD: u32 = 1u;
const TEX_FLOOR_TILES: u32 = 2u;
const TEX_CARPET: u32 = 3u;
const TEX_WALL: u32 = 4u;
const TEX_ASPHALT: u32 = 5u;
const TEX_ROAD_MARKINGS: u32 = 6u;
const TEX_GRASS: u32 = 7u;
const TEX_SOIL: u32 = 8u;
const TEX_CARBON_FIBRE: u32 = 9u;
const TEX_WOOD: u32 = 10u;

struct Light {
    // xyz: camera-frame unit vector towards the light.
    direction: vec4<f32>,
    // rgb: colour times intensity.
    color: vec4<f32>,
}

struct Globals {
    clip_from_camera: mat4x4<f32>,
    ambient: vec4<f32>,
    // x: number of lights in use (the pipeline's LIGHT_COUNT is what the shader reads).
    light_count: vec4<u32>,
    lights: array<Light, MAX_LIGHTS>,
}

@group(0) @binding(0) var<uniform> globals: Globals;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    // Per instance: rows of camera_from_mesh with the scale folded in.
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    // Rows of the normal matrix (rotation times the scale's cofactor); w: scale x, y, z.
    @location(5) n0: vec4<f32>,
    @location(6) n1: vec4<f32>,
    @location(7) n2: vec4<f32>,
    // rgb: albedo; a: specular strength.
    @location(8) color: vec4<f32>,
    // rgb: secondary colour; a: texture scale in metres.
    @location(9) secondary: vec4<f32>,
    // class_id | instance_id << 8.
    @location(10) label: u32,
}

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) p_cam: vec3<f32>,
    @location(1) n_cam: vec3<f32>,
    @location(2) p_tex: vec3<f32>,
    @location(3) n_mesh: vec3<f32>,
    @location(4) @interpolate(flat) color: vec4<f32>,
    @location(5) @interpolate(flat) secondary: vec4<f32>,
    @location(6) @interpolate(flat) label: u32,
}

struct FragOut {
    @location(0) color: vec4<f32>,
    @location(1) label: u32,
    @location(2) depth_bits: u32,
}

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    let p = vec4<f32>(v.position, 1.0);
    let p_cam = vec3<f32>(dot(v.m0, p), dot(v.m1, p), dot(v.m2, p));
    var out: VertexOut;
    out.clip = globals.clip_from_camera * vec4<f32>(p_cam, 1.0);
    out.p_cam = p_cam;
    out.n_cam = vec3<f32>(dot(v.n0.xyz, v.normal), dot(v.n1.xyz, v.normal), dot(v.n2.xyz, v.normal));
    out.p_tex = v.position * vec3<f32>(v.n0.w, v.n1.w, v.n2.w);
    out.n_mesh = v.normal;
    out.color = v.color;
    out.secondary = v.secondary;
    out.label = v.label;
    return out;
}

// ---- Deterministic noise -------------------------------------------------------------

// Uniform in [0, 1) from an integer lattice cell: a multiply-xorshift hash, three
// multiplies (cheap matters: llvmpipe runs this per fragment on the CPU).
fn hash2(c: vec2<i32>) -> f32 {
    var h = bitcast<u32>(c.x) * 0x8da6b343u + bitcast<u32>(c.y) * 0xd8163841u;
    h = (h ^ (h >> 15u)) * 0x2c1b3c6du;
    h ^= h >> 13u;
    h *= 0x297a2d39u;
    h ^= h >> 16u;
    return f32(h >> 8u) * (1.0 / 16777216.0);
}

// Smooth value noise in [0, 1), feature size 1.
fn value_noise(p: vec2<f32>) -> f32 {
    let cell = floor(p);
    let i = vec2<i32>(cell);
    let f = p - cell;
    let u = f * f * (3.0 - 2.0 * f);
    let a = hash2(i);
    let b = hash2(i + vec2<i32>(1, 0));
    let c = hash2(i + vec2<i32>(0, 1));
    let d = hash2(i + vec2<i32>(1, 1));
    return mix(mix(a, b, u.x), mix(c, d, u.x), u.y);
}

// Two octaves of value noise, in [0, 1). More octaves are invisible at camera resolutions.
fn fbm(p: vec2<f32>) -> f32 {
    return (2.0 * value_noise(p) + value_noise(p * 2.03 + vec2<f32>(17.1, 5.3))) / 3.0;
}

// ---- Procedural materials ------------------------------------------------------------

// The two mesh axes across a face: drop the dominant axis of the mesh-local normal.
fn face_uv(p: vec3<f32>, n: vec3<f32>) -> vec2<f32> {
    let a = abs(n);
    let side = select(p.xz, p.yz, a.x >= a.y);
    return select(side, p.xy, a.z >= a.x && a.z >= a.y);
}

fn asphalt(uv: vec2<f32>, base: vec3<f32>, s: f32) -> vec3<f32> {
    let q = uv / s;
    let grain = 0.75 + 0.5 * value_noise(q * 60.0);
    let blotch = 0.9 + 0.2 * value_noise(q * 3.0);
    let stone = step(0.93, hash2(vec2<i32>(floor(q * 150.0))));
    return base * grain * blotch + vec3<f32>(0.12 * stone);
}

// Returns albedo (rgb) and a multiplier on the specular term (a).
fn surface(code: u32, p: vec3<f32>, n: vec3<f32>, c1: vec3<f32>, c2: vec3<f32>, s_in: f32) -> vec4<f32> {
    let s = max(s_in, 1e-4);
    let uv = face_uv(p, n);
    let q = uv / s;
    switch code {
        case TEX_CHECKERBOARD: {
            let c = vec2<i32>(floor(q));
            let odd = ((c.x + c.y) & 1) == 1;
            return vec4<f32>(select(c1, c2, odd), 1.0);
        }
        case TEX_FLOOR_TILES: {
            let cell = floor(q);
            let f = q - cell;
            let edge = min(min(f.x, 1.0 - f.x), min(f.y, 1.0 - f.y));
            let tone = 0.9 + 0.2 * hash2(vec2<i32>(cell)) + 0.06 * (value_noise(q * 12.0) - 0.5);
            let grout = edge < 0.025;
            return vec4<f32>(select(c1 * tone, c2, grout), select(1.0, 0.2, grout));
        }
        case TEX_CARPET: {
            let t = 0.55 * value_noise(q * 6.0) + 0.45 * value_noise(q * 90.0);
            return vec4<f32>(mix(c1, c2, t), 0.0);
        }
        case TEX_WALL: {
            let t = 0.35 * fbm(q * 1.5);
            return vec4<f32>(mix(c1, c2, t), 1.0);
        }
        case TEX_ASPHALT: {
            return vec4<f32>(asphalt(uv, c1, s), 0.5);
        }
        case TEX_ROAD_MARKINGS: {
            // Always along mesh-local X, whatever face this is.
            let x = p.x;
            let y = p.y;
            let half_line = 0.03 * s;
            let dash = fract(x / (2.0 * s)) < 0.5;
            let centre = abs(y) < half_line && dash;
            let edges = abs(abs(y) - s) < half_line;
            let paint = centre || edges;
            let road = asphalt(vec2<f32>(x, y), c1, 0.5 * s);
            return vec4<f32>(select(road, c2, paint), select(0.4, 1.0, paint));
        }
        case TEX_GRASS: {
            let blades = value_noise(vec2<f32>(q.x * 120.0, q.y * 35.0));
            let patches = value_noise(q * 4.0);
            let t = 0.5 * blades + 0.5 * patches;
            return vec4<f32>(mix(c1, c2, t) * (0.85 + 0.3 * blades), 0.0);
        }
        case TEX_SOIL: {
            let t = fbm(q * 5.0);
            let pebble = step(0.96, hash2(vec2<i32>(floor(q * 40.0))));
            return vec4<f32>(mix(c1, c2, t) + vec3<f32>(0.15 * pebble), 0.0);
        }
        case TEX_CARBON_FIBRE: {
            // 2x2 twill: tow (i, j) shows the warp when (i - j) mod 4 < 2.
            let cell = vec2<i32>(floor(q));
            let f = q - floor(q);
            let warp = ((cell.x - cell.y) & 3) < 2;
            let across = select(f.y, f.x, warp);
            let along = select(f.x, f.y, warp);
            let tow = sin(PI * across) * (0.85 + 0.15 * sin(PI * along));
            let sheen = select(0.45, 1.0, warp) * tow;
            return vec4<f32>(mix(c1, c2, sheen), 0.3 + 0.7 * sheen);
        }
        case TEX_WOOD: {
            // Rings around the mesh-local X axis: stripes along X on the top and sides.
            let r = length(p.yz) / s + 0.6 * value_noise(vec2<f32>(p.x / s * 0.5, p.y / s * 2.0));
            let ring = fract(r);
            let t = smoothstep(0.0, 0.25, ring) * (1.0 - smoothstep(0.6, 1.0, ring));
            let grain = 0.93 + 0.07 * value_noise(vec2<f32>(p.x / s * 3.0, r * 30.0));
            return vec4<f32>(mix(c2, c1, t) * grain, 1.0);
        }
        default: {
            return vec4<f32>(c1, 1.0);
        }
    }
}

@fragment
fn fs_main(in: VertexOut) -> FragOut {
    let view = normalize(-in.p_cam);
    var n = normalize(in.n_cam);
    // Two-sided: light the side that faces the camera.
    if dot(n, view) < 0.0 {
        n = -n;
    }
    let s = surface(TEXTURE_KIND, in.p_tex, in.n_mesh, in.color.rgb, in.secondary.rgb, in.secondary.a);
    let albedo = s.rgb;
    let specular = in.color.a * s.a;
    // Branch-free, and x^48 by squaring instead of pow(): llvmpipe pays for every
    // instruction of every branch, and pow() is a log2/exp2 pair.
    var diffuse = globals.ambient.rgb;
    var highlight = vec3<f32>(0.0);
    for (var i = 0u; i < LIGHT_COUNT; i++) {
        let l = globals.lights[i].direction.xyz;
        let light = globals.lights[i].color.rgb;
        let ndl = dot(n, l);
        diffuse += light * max(ndl, 0.0);
        let c = max(dot(n, normalize(l + view)), 0.0);
        let c3 = c * c * c;
        let c12 = (c3 * c3) * (c3 * c3);
        let c48 = (c12 * c12) * (c12 * c12);
        highlight += light * select(0.0, c48, ndl > 0.0);
    }
    let rgb = albedo * diffuse + specular * highlight;
    var out: FragOut;
    out.color = vec4<f32>(clamp(rgb, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
    out.label = in.label;
    out.depth_bits = bitcast<u32>(in.p_cam.z);
    return out;
}
