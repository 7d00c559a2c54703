//! irv's tracer against Intel Embree 3 on the same triangles and rays (`cargo xtask bench
//! embree`; needs `libembree-dev`, which xtask installs on Debian, and the `embree`
//! feature, so nothing else links it). One thread for both: BVH build time, and rays per
//! second for incoherent closest-hit and any-hit (shadow) queries, the tracer benchmark's
//! rays (random origins in the scene's bounds, random directions). Embree runs as it
//! ships (`rtcIntersect1`, medium build quality) and with `RTC_SCENE_FLAG_ROBUST`, its
//! watertight mode, which is what irv's intersection always is. Both must find the same
//! hits (counted) or the comparison is void. Prints a Markdown table; medians of 9 runs.
//! Then probe-origin rays (many directions from one point, as a probe traces them):
//! irv one ray at a time and in packets against Embree's `rtcIntersect1` and
//! `rtcIntersect8`. `IRV_EMBREE_SCENES` (comma-separated parts of names) picks scenes.

use std::ffi::{CString, c_char, c_uint, c_void};
use std::hint::black_box;
use std::time::Instant;

use irv_bake::accel::coherent_order;
use irv_bake::{Bvh, Triangle};
use irv_sh::glam::Vec3;

mod common;

#[allow(non_camel_case_types)]
type RTCDevice = *mut c_void;
#[allow(non_camel_case_types)]
type RTCScene = *mut c_void;
#[allow(non_camel_case_types)]
type RTCGeometry = *mut c_void;

const RTC_GEOMETRY_TYPE_TRIANGLE: c_uint = 0;
const RTC_BUFFER_TYPE_INDEX: c_uint = 0;
const RTC_BUFFER_TYPE_VERTEX: c_uint = 1;
const RTC_FORMAT_UINT3: c_uint = 0x5003;
const RTC_FORMAT_FLOAT3: c_uint = 0x9003;
const RTC_SCENE_FLAG_ROBUST: c_uint = 1 << 2;
const RTC_INVALID_GEOMETRY_ID: c_uint = u32::MAX;

/// `RTCIntersectContext` as Debian's build lays it out (one instance level, no
/// minimum width): what `rtcInitIntersectContext` fills in.
#[repr(C)]
struct IntersectContext {
    flags: c_uint,
    filter: *const c_void,
    inst_id: [c_uint; 1],
}

#[repr(C, align(16))]
#[derive(Clone, Copy)]
struct Ray {
    org: [f32; 3],
    tnear: f32,
    dir: [f32; 3],
    time: f32,
    tfar: f32,
    mask: c_uint,
    id: c_uint,
    flags: c_uint,
}

#[repr(C, align(16))]
#[derive(Clone, Copy)]
struct Hit {
    ng: [f32; 3],
    u: f32,
    v: f32,
    prim_id: c_uint,
    geom_id: c_uint,
    inst_id: [c_uint; 1],
}

#[repr(C, align(16))]
#[derive(Clone, Copy)]
struct RayHit {
    ray: Ray,
    hit: Hit,
}

#[link(name = "embree3")]
unsafe extern "C" {
    fn rtcNewDevice(config: *const c_char) -> RTCDevice;
    fn rtcReleaseDevice(device: RTCDevice);
    fn rtcNewScene(device: RTCDevice) -> RTCScene;
    fn rtcSetSceneFlags(scene: RTCScene, flags: c_uint);
    fn rtcReleaseScene(scene: RTCScene);
    fn rtcNewGeometry(device: RTCDevice, kind: c_uint) -> RTCGeometry;
    fn rtcSetNewGeometryBuffer(
        geometry: RTCGeometry,
        kind: c_uint,
        slot: c_uint,
        format: c_uint,
        byte_stride: usize,
        item_count: usize,
    ) -> *mut c_void;
    fn rtcCommitGeometry(geometry: RTCGeometry);
    fn rtcAttachGeometry(scene: RTCScene, geometry: RTCGeometry) -> c_uint;
    fn rtcReleaseGeometry(geometry: RTCGeometry);
    fn rtcCommitScene(scene: RTCScene);
    fn rtcIntersect1(scene: RTCScene, context: *mut IntersectContext, rayhit: *mut RayHit);
    fn rtcOccluded1(scene: RTCScene, context: *mut IntersectContext, ray: *mut Ray);
    fn rtcIntersect8(
        valid: *const i32,
        scene: RTCScene,
        context: *mut IntersectContext,
        rayhit: *mut RayHit8,
    );
}

/// `RTCRayHit8` (structure of arrays, one instance level).
#[repr(C, align(32))]
struct RayHit8 {
    org: [[f32; 8]; 3],
    tnear: [f32; 8],
    dir: [[f32; 8]; 3],
    time: [f32; 8],
    tfar: [f32; 8],
    mask: [c_uint; 8],
    id: [c_uint; 8],
    flags: [c_uint; 8],
    ng: [[f32; 8]; 3],
    u: [f32; 8],
    v: [f32; 8],
    prim_id: [c_uint; 8],
    geom_id: [c_uint; 8],
    inst_id: [c_uint; 8],
}

#[repr(C, align(32))]
struct Valid([i32; 8]);

const RTC_INTERSECT_CONTEXT_FLAG_COHERENT: c_uint = 1;

/// Probe-origin rays: every probe's directions in packets of 8 through `rtcIntersect8`
/// (a coherent context, as the rays of a packet share an origin and lie close).
fn embree_packets(scene: RTCScene, probes: &[Vec3], dirs: &[Vec3]) -> u32 {
    let mut ctx = context();
    ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    let mut hits = 0;
    for &o in probes {
        for chunk in dirs.chunks(8) {
            let mut valid = Valid([0; 8]);
            // SAFETY: every field is plain data; zero is a valid bit pattern for each.
            let mut rh: RayHit8 = unsafe { std::mem::zeroed() };
            for (l, d) in chunk.iter().enumerate() {
                valid.0[l] = -1;
                for a in 0..3 {
                    rh.org[a][l] = o[a];
                    rh.dir[a][l] = d[a];
                }
                rh.tfar[l] = f32::INFINITY;
                rh.mask[l] = u32::MAX;
                rh.geom_id[l] = RTC_INVALID_GEOMETRY_ID;
                rh.inst_id[l] = RTC_INVALID_GEOMETRY_ID;
            }
            // SAFETY: a committed scene, an initialised context, a 32-byte aligned valid
            // mask and ray-hit packet.
            unsafe { rtcIntersect8(valid.0.as_ptr(), scene, &mut ctx, &mut rh) };
            hits += (0..chunk.len())
                .filter(|&l| rh.geom_id[l] != RTC_INVALID_GEOMETRY_ID)
                .count() as u32;
        }
    }
    hits
}

fn context() -> IntersectContext {
    IntersectContext {
        flags: 0, // RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT
        filter: std::ptr::null(),
        inst_id: [RTC_INVALID_GEOMETRY_ID],
    }
}

/// An Embree scene of `tris` (one triangle mesh), built on the device's one thread.
fn embree_scene(device: RTCDevice, tris: &[Triangle], robust: bool) -> RTCScene {
    // SAFETY: the calls follow Embree's API: buffers are allocated by Embree with the
    // sizes given and filled within them before the geometry is committed.
    unsafe {
        let scene = rtcNewScene(device);
        if robust {
            rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
        }
        let geometry = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
        let vertices = rtcSetNewGeometryBuffer(
            geometry,
            RTC_BUFFER_TYPE_VERTEX,
            0,
            RTC_FORMAT_FLOAT3,
            12,
            tris.len() * 3,
        ) as *mut [f32; 3];
        let indices = rtcSetNewGeometryBuffer(
            geometry,
            RTC_BUFFER_TYPE_INDEX,
            0,
            RTC_FORMAT_UINT3,
            12,
            tris.len(),
        ) as *mut [u32; 3];
        assert!(!vertices.is_null() && !indices.is_null(), "Embree buffers");
        for (i, t) in tris.iter().enumerate() {
            for k in 0..3 {
                *vertices.add(3 * i + k) = t.p[k].to_array();
            }
            let i = i as u32;
            *indices.add(i as usize) = [3 * i, 3 * i + 1, 3 * i + 2];
        }
        rtcCommitGeometry(geometry);
        rtcAttachGeometry(scene, geometry);
        rtcReleaseGeometry(geometry);
        rtcCommitScene(scene);
        scene
    }
}

fn ray(o: Vec3, d: Vec3) -> Ray {
    Ray {
        org: o.to_array(),
        tnear: 0.0,
        dir: d.to_array(),
        time: 0.0,
        tfar: f32::INFINITY,
        mask: u32::MAX,
        id: 0,
        flags: 0,
    }
}

fn embree_closest(scene: RTCScene, rays: &[(Vec3, Vec3)]) -> u32 {
    let mut ctx = context();
    let mut hits = 0;
    for &(o, d) in rays {
        let mut rh = RayHit {
            ray: ray(o, d),
            hit: Hit {
                ng: [0.0; 3],
                u: 0.0,
                v: 0.0,
                prim_id: RTC_INVALID_GEOMETRY_ID,
                geom_id: RTC_INVALID_GEOMETRY_ID,
                inst_id: [RTC_INVALID_GEOMETRY_ID],
            },
        };
        // SAFETY: a committed scene, an initialised context and a valid ray-hit.
        unsafe { rtcIntersect1(scene, &mut ctx, &mut rh) };
        hits += (rh.hit.geom_id != RTC_INVALID_GEOMETRY_ID) as u32;
    }
    hits
}

fn embree_any(scene: RTCScene, rays: &[(Vec3, Vec3)], t_max: f32) -> u32 {
    let mut ctx = context();
    let mut hits = 0;
    for &(o, d) in rays {
        let mut r = ray(o, d);
        r.tfar = t_max;
        // SAFETY: as above; Embree sets tfar to −∞ on a hit.
        unsafe { rtcOccluded1(scene, &mut ctx, &mut r) };
        hits += (r.tfar < 0.0) as u32;
    }
    hits
}

/// Median seconds of `f` over 9 runs, and its last result.
fn median<T>(mut f: impl FnMut() -> T) -> (f64, T) {
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..9 {
        let t = Instant::now();
        last = Some(black_box(f()));
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    (times[4], last.expect("ran"))
}

/// Probe-origin rays: 800 probes at random points of each scene's bounds, each with 256
/// spherical Fibonacci directions in [`coherent_order`], through irv one ray at a time,
/// irv's packets, Embree robust one ray at a time and Embree robust 8 at a time.
fn probe_packets(device: RTCDevice, chosen: &dyn Fn(&str) -> bool) {
    const PROBES: usize = 800;
    const DIRS: u32 = 256;
    let fib: Vec<Vec3> = (0..DIRS)
        .map(|i| irv_sh::project::spherical_fibonacci(i, DIRS))
        .collect();
    let dirs: Vec<Vec3> = coherent_order(&fib)
        .iter()
        .map(|&i| fib[i as usize])
        .collect();
    let rays = PROBES * DIRS as usize;
    println!(
        "\n| scene | probe rays Mrays/s: irv one by one / irv packets / Embree robust rtcIntersect1 / rtcIntersect8 | packets ÷ rtcIntersect1 | packets ÷ rtcIntersect8 |"
    );
    println!("|---|---|---|---|");
    for (name, tris) in common::scenes().into_iter().filter(|(n, _)| chosen(n)) {
        let (lo, hi) = common::bounds(&tris);
        let probes: Vec<Vec3> = common::rays(lo, hi, PROBES).iter().map(|r| r.0).collect();
        let bvh = Bvh::build(&tris);
        let robust = embree_scene(device, &tris, true);
        let (one, one_hits) = median(|| {
            let mut hits = 0u32;
            for &o in &probes {
                for &d in &dirs {
                    hits += bvh.closest_hit(o, d, f32::INFINITY).is_some() as u32;
                }
            }
            hits
        });
        let mut out = vec![None; dirs.len()];
        let (packets, packet_hits) = median(|| {
            let mut hits = 0u32;
            for &o in &probes {
                bvh.closest_hits_from(o, &dirs, f32::INFINITY, &mut out);
                hits += out.iter().filter(|h| h.is_some()).count() as u32;
            }
            hits
        });
        let all: Vec<(Vec3, Vec3)> = probes
            .iter()
            .flat_map(|&o| dirs.iter().map(move |&d| (o, d)))
            .collect();
        let (embree_one, embree_hits) = median(|| embree_closest(robust, &all));
        let (embree_8, embree_8_hits) = median(|| embree_packets(robust, &probes, &dirs));
        assert_eq!(
            one_hits, packet_hits,
            "{name}: packets must find each ray's hit"
        );
        let agree = |a: u32, b: u32| (a as f64 - b as f64).abs() <= 1e-3 * rays as f64;
        assert!(
            agree(one_hits, embree_hits) && agree(one_hits, embree_8_hits),
            "{name}: hits differ: irv {one_hits}, Embree {embree_hits}, 8 wide {embree_8_hits}"
        );
        let mrays = |s: f64| rays as f64 / s / 1e6;
        println!(
            "| {name} | {:.2} / {:.2} / {:.2} / {:.2} | {:.2} | {:.2} |",
            mrays(one),
            mrays(packets),
            mrays(embree_one),
            mrays(embree_8),
            embree_one / packets,
            embree_8 / packets,
        );
        // SAFETY: made above and not used again.
        unsafe { rtcReleaseScene(robust) };
    }
}

fn main() {
    // `cargo bench` passes `--bench`; nothing else is read.
    let config = CString::new("threads=1").expect("no NUL");
    // SAFETY: a NUL-terminated configuration string.
    let device = unsafe { rtcNewDevice(config.as_ptr()) };
    assert!(!device.is_null(), "rtcNewDevice failed");
    const RAYS: usize = 200_000;
    println!(
        "| scene | build ms: irv / Embree / robust | closest Mrays/s: irv / Embree / robust | irv ÷ robust | any-hit Mrays/s: irv / robust | irv ÷ robust |"
    );
    println!("|---|---|---|---|---|---|");
    // `IRV_EMBREE_SCENES=doorway,soup`: only the scenes whose names contain one of these.
    let only = std::env::var("IRV_EMBREE_SCENES").ok();
    let chosen = |name: &str| {
        only.as_deref()
            .is_none_or(|o| o.split(',').any(|part| name.contains(part)))
    };
    for (name, tris) in common::scenes().into_iter().filter(|(n, _)| chosen(n)) {
        let (lo, hi) = common::bounds(&tris);
        let rays = common::rays(lo, hi, RAYS);
        let shadow_t = (hi - lo).length() * 0.25;
        let (irv_build, bvh) = median(|| Bvh::build(&tris));
        // SAFETY (both): each scene is released as soon as it is built.
        let (fast_build, ()) =
            median(|| unsafe { rtcReleaseScene(embree_scene(device, &tris, false)) });
        let fast = embree_scene(device, &tris, false);
        let (robust_build, ()) =
            median(|| unsafe { rtcReleaseScene(embree_scene(device, &tris, true)) });
        let robust = embree_scene(device, &tris, true);
        let (irv_closest, irv_hits) = median(|| {
            rays.iter()
                .filter(|(o, d)| bvh.closest_hit(*o, *d, f32::INFINITY).is_some())
                .count() as u32
        });
        let (fast_closest, fast_hits) = median(|| embree_closest(fast, &rays));
        let (robust_closest, robust_hits) = median(|| embree_closest(robust, &rays));
        let (irv_any, irv_any_hits) = median(|| {
            rays.iter()
                .filter(|(o, d)| bvh.any_hit(*o, *d, shadow_t))
                .count() as u32
        });
        let (robust_any, robust_any_hits) = median(|| embree_any(robust, &rays, shadow_t));
        // The same rays must find the same surfaces (a few edge cases may differ).
        let agree = |a: u32, b: u32| (a as f64 - b as f64).abs() <= 1e-3 * RAYS as f64;
        assert!(
            agree(irv_hits, robust_hits) && agree(irv_hits, fast_hits),
            "{name}: hits differ: irv {irv_hits}, Embree {fast_hits}, robust {robust_hits}"
        );
        assert!(
            agree(irv_any_hits, robust_any_hits),
            "{name}: shadow hits differ: irv {irv_any_hits}, Embree {robust_any_hits}"
        );
        let mrays = |s: f64| RAYS as f64 / s / 1e6;
        println!(
            "| {name} | {:.3} / {:.3} / {:.3} | {:.2} / {:.2} / {:.2} | {:.2} | {:.2} / {:.2} | {:.2} |",
            irv_build * 1e3,
            fast_build * 1e3,
            robust_build * 1e3,
            mrays(irv_closest),
            mrays(fast_closest),
            mrays(robust_closest),
            robust_closest / irv_closest,
            mrays(irv_any),
            mrays(robust_any),
            robust_any / irv_any,
        );
        // SAFETY: both scenes were made above and are not used again.
        unsafe {
            rtcReleaseScene(fast);
            rtcReleaseScene(robust);
        }
    }
    probe_packets(device, &chosen);
    // SAFETY: every scene is released.
    unsafe { rtcReleaseDevice(device) };
}
