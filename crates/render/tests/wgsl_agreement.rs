//! `shaders/irv_sample.wgsl` against `irv-runtime`: the same irradiance on random points
//! of a random adaptive volume (links, junctions, sparse gradients, invalid samples,
//! visibility lattices), in
//! every mode, run through wgpu on Vulkan (lavapipe in CI). With `CI=true` a missing
//! Vulkan adapter fails the test instead of skipping it.

use irv_format::layout::validity;
use irv_format::{AlignedBytes, Coefficients, Encoding, Gradients, Metadata, VolumeData};
use irv_render::{GpuVolume, IRV_SAMPLE_WGSL};
use irv_runtime::{Mode, Volume};
use irv_sh::glam::{Vec3, Vec4};

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn f32(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
}

fn volume() -> VolumeData {
    let (min, max, dims) = ([-1.0, 0.0, 2.0], [3.0, 2.0, 4.0], [2, 1, 1]);
    let tree = irv_format::build_octree(min, max, dims, 3, |level, m, _| {
        let h = ((m[0] * 64.0) as i64 as u64) << 8
            ^ ((m[1] * 64.0) as i64 as u64) << 24
            ^ ((m[2] * 64.0) as i64 as u64) << 40
            ^ level as u64;
        level == 0 || Rng(h).next() % 5 < 2
    })
    .unwrap();
    assert!(!tree.links.is_empty());
    let n = tree.positions.len();
    let mut rng = Rng(5);
    let values: Vec<f32> = (0..n * 27)
        .map(|k| {
            if k % 27 < 3 {
                0.5 + rng.f32()
            } else {
                0.4 * (rng.f32() - 0.5)
            }
        })
        .collect();
    let chosen: Vec<u32> = (0..n as u32).filter(|s| s % 3 != 0).collect();
    let gradients = Gradients {
        values: (0..chosen.len() * 81).map(|_| rng.f32() - 0.5).collect(),
        samples: chosen,
    };
    let mut flags = vec![validity::VALID; n];
    // Dilated samples, which count only where no traced sample has weight.
    for s in (3..n).step_by(11) {
        flags[s] = validity::VALID | validity::DILATED;
    }
    for s in (7..n).step_by(29) {
        flags[s] = 0;
    }
    // Visibility lattices on every third leaf, with palettes of every index width: a
    // wall-like split along a random axis, some points seeing nothing, the rest random.
    let mut leaves = Vec::new();
    for (i, node) in tree.nodes.iter().enumerate() {
        if node.first_child != irv_format::layout::NO_CHILD || i % 3 != 0 {
            continue;
        }
        let axis = rng.next() as usize % 3;
        let colours = [1u64, 2, 3, 9, 40][rng.next() as usize % 5];
        let palette: Vec<u8> = (0..colours).map(|_| rng.next() as u8).collect();
        let lattice = (0..125)
            .map(|p: usize| {
                let along = [p % 5, p / 5 % 5, p / 25][axis];
                match (along, rng.next() % 4) {
                    (2, _) => 0,
                    (a, 0) if a < 2 => 0b0101_0101 << (axis.min(1)),
                    _ => palette[rng.next() as usize % palette.len()],
                }
            })
            .collect();
        leaves.push((i as u32, lattice));
    }
    VolumeData {
        bounds_min: min,
        bounds_max: max,
        root_dims: dims,
        min_level: 0,
        max_level: 3,
        bands: 3,
        nodes: tree.nodes,
        links: tree.links,
        positions: tree.positions,
        coefficients: Coefficients::encode(&values, 3, Encoding::F32).0,
        gradients: Some(gradients),
        validity: flags,
        metadata: Metadata {
            generator: "wgsl agreement test".into(),
            ..Default::default()
        },
        path: None,
        visibility: Some(irv_format::Visibility { side: 4, leaves }),
    }
}

/// The test volume, serialised and aligned for `Volume::from_bytes`.
fn volume_bytes() -> AlignedBytes {
    AlignedBytes::copy_from(&irv_format::to_bytes(&volume()).unwrap())
}

const ENTRY: &str = r#"
@group(1) @binding(0) var<storage, read> irv_test_queries: array<vec4<f32>>;
@group(1) @binding(1) var<storage, read_write> irv_test_out: array<vec4<f32>>;

@compute @workgroup_size(64)
fn irv_test_main(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&irv_test_out) {
        return;
    }
    let q = irv_test_queries[2u * i];
    let n = irv_test_queries[2u * i + 1u];
    irv_test_out[i] = vec4<f32>(irv_irradiance(q.xyz, n.xyz, u32(q.w)), 0.0);
}

// The first 29 vec4 are an ObjectConstants, then (vertex, normal) pairs.
@compute @workgroup_size(64)
fn irv_test_object(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&irv_test_out) {
        return;
    }
    var k: array<vec4<f32>, 29>;
    for (var j = 0u; j < 29u; j += 1u) {
        k[j] = irv_test_queries[j];
    }
    let v = irv_test_queries[29u + 2u * i];
    let n = irv_test_queries[30u + 2u * i];
    irv_test_out[i] = vec4<f32>(irv_object_irradiance(k, v.xyz, n.xyz), 0.0);
}
"#;

fn device() -> Option<(wgpu::Device, wgpu::Queue, String)> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::VULKAN,
        flags: wgpu::InstanceFlags::VALIDATION,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let adapter = match pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::None,
        compatible_surface: None,
        ..Default::default()
    })) {
        Ok(a) => a,
        Err(e) => {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "CI=true and no Vulkan adapter (install mesa-vulkan-drivers): {e}"
            );
            eprintln!("skipping: no Vulkan adapter ({e}); CI=true makes this a failure");
            return None;
        }
    };
    let name = adapter.get_info().name;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("irv wgsl test"),
        ..Default::default()
    }))
    .expect("a device from the adapter");
    Some((device, queue, name))
}

#[test]
fn wgsl_matches_the_runtime_in_every_mode() {
    let Some((device, queue, name)) = device() else {
        return;
    };
    let bytes = volume_bytes();
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let gpu = GpuVolume::new(&device, &vol).unwrap();

    // Random points (some outside the bounds) and normals, each in every mode.
    let mut rng = Rng(9);
    let points: Vec<(Vec3, Vec3)> = (0..400)
        .map(|_| {
            let p = Vec3::new(
                -1.2 + 4.4 * rng.f32(),
                -0.1 + 2.2 * rng.f32(),
                1.9 + 2.2 * rng.f32(),
            );
            let n = Vec3::new(rng.f32() - 0.5, rng.f32() - 0.5, rng.f32() - 0.5).normalize();
            (p, n)
        })
        .collect();
    let mut queries: Vec<f32> = Vec::new();
    let mut expect: Vec<Vec3> = Vec::new();
    for mode in Mode::ALL {
        for &(p, n) in &points {
            queries.extend(p.extend(mode.wgsl_index() as f32).to_array());
            queries.extend(n.extend(0.0).to_array());
            expect.push(vol.irradiance(p, n, mode));
        }
    }
    let got = run(
        &device,
        &queue,
        &gpu,
        "irv_test_main",
        &queries,
        expect.len(),
    );
    let mut worst = [0.0f32; 5];
    for (k, (g, e)) in got.iter().zip(&expect).enumerate() {
        let m = k / points.len();
        let err = (g.truncate() - *e).abs().max_element() / (1.0 + e.abs().max_element());
        worst[m] = worst[m].max(err);
        assert!(
            err < 2e-4,
            "{:?} at {}: GPU {} vs CPU {e} (adapter {name})",
            Mode::ALL[m],
            points[k % points.len()].0,
            g.truncate()
        );
    }
    println!("adapter {name}: worst relative difference per mode {worst:?}");
}

/// Runs `entry` of the module plus the test entries over `queries`, `count` results.
fn run(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    gpu: &GpuVolume,
    entry: &str,
    queries: &[f32],
    count: usize,
) -> Vec<Vec4> {
    use wgpu::util::DeviceExt;
    let query_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("queries"),
        contents: bytemuck::cast_slice(queries),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let out_bytes = (count * 16) as u64;
    let out_buf = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("out"),
        size: out_bytes,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let read_buf = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("read"),
        size: out_bytes,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let source = format!("{IRV_SAMPLE_WGSL}\n{ENTRY}");
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("irv_sample.wgsl + test entry"),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let storage = |binding, read_only| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    let test_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("test io"),
        entries: &[storage(0, true), storage(1, false)],
    });
    let test_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("test io"),
        layout: &test_layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: query_buf.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: out_buf.as_entire_binding(),
            },
        ],
    });
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("irv test"),
        bind_group_layouts: &[Some(&gpu.layout), Some(&test_layout)],
        immediate_size: 0,
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("irv test"),
        layout: Some(&layout),
        module: &module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &gpu.bind_group, &[]);
        pass.set_bind_group(1, &test_group, &[]);
        pass.dispatch_workgroups(count.div_ceil(64) as u32, 1, 1);
    }
    encoder.copy_buffer_to_buffer(&out_buf, 0, &read_buf, 0, out_bytes);
    queue.submit([encoder.finish()]);
    read_buf
        .slice(..)
        .map_async(wgpu::MapMode::Read, |r| r.unwrap());
    device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let view = read_buf.slice(..).get_mapped_range().expect("mapped");
    let got: Vec<Vec4> = bytemuck::cast_slice::<u8, f32>(&view)
        .chunks_exact(4)
        .map(Vec4::from_slice)
        .collect();

    got
}

#[test]
fn wgsl_object_lighting_matches_the_cpu_constants() {
    let Some((device, queue, name)) = device() else {
        return;
    };
    let bytes = volume_bytes();
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let gpu = GpuVolume::new(&device, &vol).unwrap();
    let k = vol
        .object_lighting::<9>(Vec3::new(0.7, 1.1, 2.9), Mode::Taylor)
        .constants();
    let mut queries: Vec<f32> = k.to_floats().to_vec();
    let mut expect = Vec::new();
    let mut rng = Rng(21);
    for _ in 0..100 {
        let v = Vec3::new(0.7, 1.1, 2.9) + Vec3::new(rng.f32(), rng.f32(), rng.f32()) - 0.5;
        let n = Vec3::new(rng.f32() - 0.5, rng.f32() - 0.5, rng.f32() - 0.5).normalize();
        queries.extend(v.extend(0.0).to_array());
        queries.extend(n.extend(0.0).to_array());
        expect.push(k.irradiance(v, n));
    }
    let got = run(
        &device,
        &queue,
        &gpu,
        "irv_test_object",
        &queries,
        expect.len(),
    );
    for (g, e) in got.iter().zip(&expect) {
        let err = (g.truncate() - *e).abs().max_element() / (1.0 + e.abs().max_element());
        assert!(
            err < 1e-5,
            "GPU {} vs CPU {e} (adapter {name})",
            g.truncate()
        );
    }
}
