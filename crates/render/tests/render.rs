//! The renderer on analytic volumes, through wgpu (lavapipe in CI; with `CI=true` a
//! missing adapter fails instead of skipping): what a pixel shows is what the volume and
//! the shading model say, objects lit per vertex agree with per pixel where the Taylor
//! step is exact, the debug views draw what they claim, frames are deterministic, and bad
//! settings are errors.

use irv_format::layout::validity;
use irv_format::{AlignedBytes, Coefficients, Encoding, Metadata, VolumeData};
use irv_render::{
    Camera, FrameSettings, Gpu, Mesh, Object, ObjectShading, RenderError, Renderer, Slice,
    SliceShows, Sun, Tile, ToneMap, View,
};
use irv_runtime::{Mode, Volume};
use irv_sh::glam::Vec3;

fn gpu() -> Option<Gpu> {
    match Gpu::new(true) {
        Ok(g) => Some(g),
        Err(e) => {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "CI=true and no GPU adapter (install mesa-vulkan-drivers): {e}"
            );
            eprintln!("skipping: {e}; CI=true makes this a failure");
            None
        }
    }
}

/// A 4 m cube volume, 4³ root cells, radiance SH per sample from `field(position)`;
/// samples for which `invalid` holds are flagged invalid.
fn volume(field: impl Fn(Vec3) -> [f32; 27], invalid: impl Fn(Vec3) -> bool) -> AlignedBytes {
    AlignedBytes::copy_from(&irv_format::to_bytes(&volume_data(field, invalid)).unwrap())
}

/// What [`volume`] writes.
fn volume_data(field: impl Fn(Vec3) -> [f32; 27], invalid: impl Fn(Vec3) -> bool) -> VolumeData {
    let (min, max, dims) = ([0.0; 3], [4.0; 3], [4, 4, 4]);
    let tree = irv_format::build_octree(min, max, dims, 0, |_, _, _| false).unwrap();
    let values: Vec<f32> = tree
        .positions
        .iter()
        .flat_map(|p| field(Vec3::from_array(*p)))
        .collect();
    let flags = tree
        .positions
        .iter()
        .map(|p| {
            if invalid(Vec3::from_array(*p)) {
                0
            } else {
                validity::VALID
            }
        })
        .collect();
    VolumeData {
        bounds_min: min,
        bounds_max: max,
        root_dims: dims,
        min_level: 0,
        max_level: 0,
        bands: 3,
        nodes: tree.nodes,
        links: tree.links,
        positions: tree.positions,
        coefficients: Coefficients::encode(&values, 3, Encoding::F32).0,
        gradients: None,
        validity: flags,
        metadata: Metadata {
            generator: "render test".into(),
            ..Default::default()
        },
        path: None,
        visibility: None,
    }
}

/// Constant radiance `l` in every direction: L00 = l·√(4π), so E(n) = π·l for every n.
fn constant(l: Vec3) -> [f32; 27] {
    let y00 = (4.0 * std::f32::consts::PI).sqrt();
    let mut c = [0.0; 27];
    c[..3].copy_from_slice(&(l * y00).to_array());
    c
}

/// A floor quad over the volume's base at height `y`.
fn floor(y: f32, albedo: Vec3) -> Mesh {
    let mut m = Mesh::default();
    let (a, b, c, d) = (
        Vec3::new(0.0, y, 0.0),
        Vec3::new(4.0, y, 0.0),
        Vec3::new(4.0, y, 4.0),
        Vec3::new(0.0, y, 4.0),
    );
    m.push_triangle([a, c, b], albedo, Vec3::ZERO);
    m.push_triangle([a, d, c], albedo, Vec3::ZERO);
    m
}

fn camera() -> Camera {
    Camera::look_at(Vec3::new(2.0, 3.5, 6.5), Vec3::new(2.0, 1.0, 2.0))
}

fn settings(objects: Vec<Object>) -> FrameSettings<'static> {
    FrameSettings {
        width: 96,
        height: 72,
        exposure: Some(1.0),
        objects,
        ..FrameSettings::new(camera())
    }
}

#[test]
fn constant_light_shows_albedo_times_radiance_everywhere() {
    let Some(gpu) = gpu() else { return };
    let l = Vec3::new(0.5, 0.25, 0.125);
    let bytes = volume(|_| constant(l), |_| false);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let albedo = Vec3::new(0.8, 0.6, 0.4);
    let r = Renderer::new(&gpu, &vol, &floor(0.0, albedo)).unwrap();
    let objects = vec![
        Object::sphere(Vec3::new(1.3, 1.5, 2.0), 0.5, ObjectShading::PerVertex),
        Object::sphere(Vec3::new(2.7, 1.5, 2.0), 0.5, ObjectShading::PerPixel),
    ];
    for mode in [Mode::Nearest, Mode::Trilinear, Mode::Taylor, Mode::Tricubic] {
        let img = r
            .render(
                &gpu,
                &vol,
                &FrameSettings {
                    mode,
                    ..settings(objects.clone())
                },
            )
            .unwrap();
        // The Lambertian floor: albedo · E / π = albedo · l.
        let expect = albedo * l;
        let floor_pixels: Vec<_> = img
            .linear
            .iter()
            .filter(|p| p[3] == 0.0 && p[0] > 0.0)
            .collect();
        assert!(
            floor_pixels.len() > 1000,
            "{} floor pixels",
            floor_pixels.len()
        );
        for p in floor_pixels {
            let got = Vec3::new(p[0], p[1], p[2]);
            assert!(
                (got - expect).abs().max_element() < 1e-4,
                "{mode:?}: {got} vs {expect}"
            );
        }
        // Both spheres (grey 0.8) see the same light whichever path lights them.
        for k in 0..2 {
            assert!(
                img.object_pixels(k) > 100,
                "object {k} covers {}",
                img.object_pixels(k)
            );
            let got = img.object_mean(k).unwrap();
            assert!(
                (got - 0.8 * l).abs().max_element() < 1e-4,
                "{mode:?} object {k}: {got}"
            );
        }
    }
}

/// Radiance linear in position (each coefficient of its own slope): trilinear
/// reproduces it exactly, so per-pixel shading of a sphere is exact and the per-vertex
/// Taylor step from the centroid is exact too — the two paths must agree.
#[test]
fn per_vertex_object_lighting_matches_per_pixel_for_a_linear_field() {
    let Some(gpu) = gpu() else { return };
    let field = |p: Vec3| {
        let mut c = [0.0f32; 27];
        for (i, v) in c.iter_mut().enumerate() {
            let slope = Vec3::new(
                ((i * 7) % 5) as f32 - 2.0,
                ((i * 3) % 7) as f32 - 3.0,
                ((i * 5) % 3) as f32 - 1.0,
            ) * 0.02;
            *v = if i < 3 { 1.5 } else { 0.0 } + slope.dot(p);
        }
        c
    };
    let bytes = volume(field, |_| false);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let r = Renderer::new(&gpu, &vol, &Mesh::default()).unwrap();
    let at = Vec3::new(2.1, 1.6, 1.9);
    let mut means = Vec::new();
    for shading in [ObjectShading::PerVertex, ObjectShading::PerPixel] {
        let img = r
            .render(
                &gpu,
                &vol,
                &FrameSettings {
                    mode: Mode::Trilinear,
                    ..settings(vec![Object::sphere(at, 0.6, shading)])
                },
            )
            .unwrap();
        means.push(img.object_mean(0).unwrap());
    }
    let rel = (means[0] - means[1]).abs().max_element() / means[1].max_element();
    assert!(
        rel < 2e-3,
        "per vertex {} vs per pixel {}",
        means[0],
        means[1]
    );
}

#[test]
fn debug_views_draw_probes_cells_validity_and_the_slice() {
    let Some(gpu) = gpu() else { return };
    let l = Vec3::splat(0.3);
    // One invalid sample, in view near the middle.
    let bad = Vec3::new(2.0, 2.0, 3.0);
    let bytes = volume(|_| constant(l), |p| p == bad);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let r = Renderer::new(&gpu, &vol, &floor(0.0, Vec3::splat(0.5))).unwrap();
    let count = |img: &irv_render::Image, pred: &dyn Fn([u8; 4]) -> bool| {
        img.rgba8
            .chunks_exact(4)
            .filter(|c| pred([c[0], c[1], c[2], c[3]]))
            .count()
    };
    let lit = r.render(&gpu, &vol, &settings(vec![])).unwrap();
    // Probes: 125 small spheres, each as bright as a lit 0.8 surface, over a floor
    // dimmed to 35 %: more bright pixels than the lit view's floor alone gives.
    let probes = r
        .render(
            &gpu,
            &vol,
            &FrameSettings {
                view: View::Probes,
                ..settings(vec![])
            },
        )
        .unwrap();
    let bright = |c: [u8; 4]| c[0] > 120;
    let floor_bright = count(&lit, &bright);
    assert!(floor_bright > 1000);
    let probe_bright = count(&probes, &bright);
    assert!(
        probe_bright > 50 && probe_bright < floor_bright,
        "probes {probe_bright}, lit floor {floor_bright}"
    );
    // Validity: exactly one red probe, the others green.
    let validity = r
        .render(
            &gpu,
            &vol,
            &FrameSettings {
                view: View::Validity,
                ..settings(vec![])
            },
        )
        .unwrap();
    let red = count(&validity, &|c| c[0] > 150 && c[1] < 60 && c[2] < 60);
    let green = count(&validity, &|c| c[1] > 90 && c[0] < c[1] && c[2] < c[1]);
    assert!(red > 0 && red * 20 < green, "red {red}, green {green}");
    // Cells: level-0 edges are drawn light grey, which the dimmed floor never is.
    let cells = r
        .render(
            &gpu,
            &vol,
            &FrameSettings {
                view: View::Cells,
                ..settings(vec![])
            },
        )
        .unwrap();
    let grey = |c: [u8; 4]| c[0] > 200 && c[1] > 200 && c[2] > 200;
    assert!(
        count(&cells, &grey) > 300,
        "{} edge pixels",
        count(&cells, &grey)
    );
    assert_eq!(count(&lit, &grey), 0);
    // Slice against itself: zero error everywhere, the ramp's dark blue.
    let slice = Slice {
        axis: 2,
        at: 2.0,
        shows: SliceShows::ErrorAgainst {
            reference: &vol,
            max_error: 0.5,
        },
        resolution: 16,
    };
    let img = r
        .render(
            &gpu,
            &vol,
            &FrameSettings {
                view: View::Slice(slice),
                ..settings(vec![])
            },
        )
        .unwrap();
    let blue = count(&img, &|c| c[2] > c[0] + 20 && c[2] > c[1] + 20);
    assert!(blue > 1000, "{blue} zero-error pixels");
}

#[test]
fn frames_are_deterministic() {
    let Some(gpu) = gpu() else { return };
    let bytes = volume(
        |p| constant(Vec3::new(0.2, 0.3, 0.4) * (1.0 + 0.1 * p.x)),
        |_| false,
    );
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let r = Renderer::new(&gpu, &vol, &floor(0.0, Vec3::splat(0.5))).unwrap();
    let s = settings(vec![Object::sphere(
        Vec3::splat(2.0),
        0.5,
        ObjectShading::PerVertex,
    )]);
    let a = r.render(&gpu, &vol, &s).unwrap();
    let b = r.render(&gpu, &vol, &s).unwrap();
    assert_eq!(a.rgba8, b.rgba8);
}

#[test]
fn bad_frame_settings_are_errors() {
    let Some(gpu) = gpu() else { return };
    let bytes = volume(|_| constant(Vec3::ONE), |_| false);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let r = Renderer::new(&gpu, &vol, &Mesh::default()).unwrap();
    let bad = [
        FrameSettings {
            width: 0,
            ..settings(vec![])
        },
        FrameSettings {
            height: 1 << 20,
            ..settings(vec![])
        },
        FrameSettings {
            camera: Camera::look_at(Vec3::ONE, Vec3::ONE),
            ..settings(vec![])
        },
        FrameSettings {
            exposure: Some(f32::NAN),
            ..settings(vec![])
        },
        FrameSettings {
            surface_bias: -1.0,
            ..settings(vec![])
        },
        settings(vec![Object::sphere(
            Vec3::NAN,
            1.0,
            ObjectShading::PerVertex,
        )]),
    ];
    for s in bad {
        match r.render(&gpu, &vol, &s) {
            Err(RenderError::BadSettings(m)) => assert!(!m.is_empty()),
            other => panic!("{:?}: {other:?}", s.camera),
        }
    }
}

/// `draw` into a target of another format (a window surface is often BGRA) gives the
/// same picture as `render`; so does `render` of a BGRA renderer.
#[test]
fn drawing_into_a_bgra_target_gives_the_same_image() {
    let Some(gpu) = gpu() else { return };
    let bytes = volume(
        |p| constant(Vec3::new(0.3, 0.2, 0.1) * (1.0 + 0.2 * p.y)),
        |_| false,
    );
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let scene = floor(0.0, Vec3::new(0.7, 0.5, 0.3));
    let s = FrameSettings {
        view: View::Probes,
        ..settings(vec![Object::sphere(
            Vec3::splat(2.0),
            0.5,
            ObjectShading::PerVertex,
        )])
    };
    let rgba = Renderer::new(&gpu, &vol, &scene)
        .unwrap()
        .render(&gpu, &vol, &s)
        .unwrap();
    let format = wgpu::TextureFormat::Bgra8UnormSrgb;
    let bgra = Renderer::with_format(&gpu, &vol, &scene, format).unwrap();
    assert_eq!(bgra.render(&gpu, &vol, &s).unwrap().rgba8, rgba.rgba8);
    // Into a texture of our own, read back by hand.
    let texture = gpu.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("target"),
        size: wgpu::Extent3d {
            width: s.width,
            height: s.height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let exposure = bgra
        .draw(&gpu, &vol, &s, &texture.create_view(&Default::default()))
        .unwrap();
    assert_eq!(exposure, rgba.exposure);
    let row = (s.width * 4).div_ceil(256) * 256;
    let buffer = gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: (row * s.height) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    encoder.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: None,
            },
        },
        texture.size(),
    );
    gpu.queue.submit([encoder.finish()]);
    buffer
        .slice(..)
        .map_async(wgpu::MapMode::Read, |r| r.unwrap());
    gpu.device
        .poll(wgpu::PollType::wait_indefinitely())
        .unwrap();
    let data = buffer.slice(..).get_mapped_range().unwrap();
    let mut got = Vec::new();
    for y in 0..s.height as usize {
        for p in data[y * row as usize..][..s.width as usize * 4].chunks_exact(4) {
            got.extend_from_slice(&[p[2], p[1], p[0], p[3]]);
        }
    }
    assert_eq!(got, rgba.rgba8);
    // A target of the wrong size is an error, not a panic.
    let small = gpu.device.create_texture(&wgpu::TextureDescriptor {
        size: wgpu::Extent3d {
            width: 8,
            height: 8,
            depth_or_array_layers: 1,
        },
        ..wgpu::TextureDescriptor {
            label: None,
            size: texture.size(),
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        }
    });
    assert!(matches!(
        bgra.draw(&gpu, &vol, &s, &small.create_view(&Default::default())),
        Err(RenderError::Gpu(_))
    ));
}

/// Mesh `mesh` as a transfer file of unshadowed transfer, `albedo/π · Â_l · Y_i(n)` per
/// triangle-list vertex: what PRT shading must turn into the per-vertex irradiance path.
fn unshadowed_transfer(mesh: &Mesh, albedo: f32) -> AlignedBytes {
    use irv_format::transfer::TransferVertex;
    let mut vectors = Vec::new();
    for n in &mesh.normals {
        let y = irv_sh::basis::eval_basis_fixed::<9>(*n);
        for (i, y) in y.iter().enumerate() {
            let l = (i as f32).sqrt() as usize;
            let a = irv_sh::convolve::clamped_cosine_zonal_f32(l);
            vectors.extend([albedo / std::f32::consts::PI * a * y; 3]);
        }
    }
    let data = irv_format::TransferData {
        bands: 3,
        kind: irv_format::TransferKind::Unshadowed,
        bounces: 0,
        rays: 0,
        meshes: vec![irv_format::TransferMesh {
            name: "sphere".into(),
            vertices: mesh
                .positions
                .iter()
                .zip(&mesh.normals)
                .map(|(p, n)| TransferVertex {
                    position: p.to_array(),
                    normal: n.normalize().to_array(),
                })
                .collect(),
            indices: (0..mesh.len() as u32).collect(),
            vectors,
        }],
        metadata: Default::default(),
    };
    AlignedBytes::copy_from(&irv_format::transfer_to_bytes(&data).unwrap())
}

/// A field whose coefficients change linearly across the volume, lit more from +x.
fn sloped(p: Vec3) -> [f32; 27] {
    let mut c = [0.0f32; 27];
    for (i, v) in c.iter_mut().enumerate() {
        let slope = Vec3::new(
            ((i * 7) % 5) as f32 - 2.0,
            ((i * 3) % 7) as f32 - 3.0,
            ((i * 5) % 3) as f32 - 1.0,
        ) * 0.02;
        *v = match i {
            0..3 => 1.5,
            9..12 => 0.6, // L1 along x
            _ => 0.0,
        } + slope.dot(p);
    }
    c
}

#[test]
fn prt_objects_with_unshadowed_transfer_match_per_vertex_lighting() {
    let Some(gpu) = gpu() else { return };
    let bytes = volume(sloped, |_| false);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let r = Renderer::new(&gpu, &vol, &Mesh::default()).unwrap();
    let at = Vec3::new(2.1, 1.6, 1.9);
    let sphere = Object::sphere(at, 0.6, ObjectShading::PerVertex);
    let transfer = unshadowed_transfer(&sphere.mesh, 0.8);
    let file = irv_format::Transfer::from_bytes(transfer.as_bytes()).unwrap();
    let prt = Object::with_transfer(&file, 0, at, irv_sh::glam::Quat::IDENTITY).unwrap();
    let frame = |o: Object| FrameSettings {
        mode: Mode::Trilinear,
        ..settings(vec![o])
    };
    let a = r.render(&gpu, &vol, &frame(sphere)).unwrap();
    let b = r.render(&gpu, &vol, &frame(prt)).unwrap();
    let (ma, mb) = (a.object_mean(0).unwrap(), b.object_mean(0).unwrap());
    let rel = (ma - mb).abs().max_element() / ma.max_element();
    assert!(rel < 2e-3, "per vertex {ma} vs PRT {mb}");
    // Pixel by pixel too: the same object pixels, the same radiance.
    let mut worst = 0.0f32;
    for (p, q) in a.linear.iter().zip(&b.linear) {
        assert_eq!(p[3], q[3], "the same pixels show the object");
        if p[3] == 1.0 {
            worst = worst.max(
                (Vec3::from_slice(p) - Vec3::from_slice(q))
                    .abs()
                    .max_element(),
            );
        }
    }
    assert!(worst < 2e-3 * ma.max_element(), "{worst}");
}

#[test]
fn prt_objects_turn_with_their_rotation() {
    let Some(gpu) = gpu() else { return };
    let bytes = volume(sloped, |_| false);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let r = Renderer::new(&gpu, &vol, &Mesh::default()).unwrap();
    let at = Vec3::new(2.0, 1.6, 2.0);
    let sphere = Object::sphere(at, 0.6, ObjectShading::PerVertex);
    let transfer = unshadowed_transfer(&sphere.mesh, 0.8);
    let file = irv_format::Transfer::from_bytes(transfer.as_bytes()).unwrap();
    // A quarter turn about y maps the UV sphere (32 longitudes) onto itself: turned
    // consistently (positions, normals and lighting), the image is the same.
    let render = |q| {
        let o = Object::with_transfer(&file, 0, at, q).unwrap();
        r.render(
            &gpu,
            &vol,
            &FrameSettings {
                mode: Mode::Trilinear,
                ..settings(vec![o])
            },
        )
        .unwrap()
    };
    let still = render(irv_sh::glam::Quat::IDENTITY);
    let turned = render(irv_sh::glam::Quat::from_rotation_y(
        std::f32::consts::FRAC_PI_2,
    ));
    let scale = still.object_mean(0).unwrap().max_element();
    let diff = |a: &irv_render::Image, b: &irv_render::Image| {
        a.linear
            .iter()
            .zip(&b.linear)
            .filter(|(p, q)| p[3] == 1.0 && q[3] == 1.0)
            .map(|(p, q)| {
                (Vec3::from_slice(p) - Vec3::from_slice(q))
                    .abs()
                    .max_element()
            })
            .fold(0.0f32, f32::max)
            / scale
    };
    let d = diff(&still, &turned);
    assert!(d < 0.01, "turning the object changed its shading by {d}");
    // With the lighting left unturned (the transfer rotated by hand instead, as if
    // the runtime forgot the inverse rotation) the picture does change.
    let wrong = {
        let mut o = Object::with_transfer(&file, 0, at, irv_sh::glam::Quat::IDENTITY).unwrap();
        let q = irv_sh::glam::Quat::from_rotation_y(std::f32::consts::FRAC_PI_2);
        for p in &mut o.mesh.positions {
            *p = q * *p;
        }
        for n in &mut o.mesh.normals {
            *n = q * *n;
        }
        r.render(
            &gpu,
            &vol,
            &FrameSettings {
                mode: Mode::Trilinear,
                ..settings(vec![o])
            },
        )
        .unwrap()
    };
    assert!(
        diff(&still, &wrong) > 5.0 * d.max(1e-3),
        "the test must tell the two apart"
    );
}

#[test]
fn objects_can_be_lit_from_path_samples_instead_of_the_volume() {
    let Some(gpu) = gpu() else { return };
    // Path samples of the same linear field along a straight walk, with its exact
    // gradient: lit from the path, an object off the path sees what the volume gives.
    let walk = |t: f32| Vec3::new(0.8 + 0.6 * t, 1.5, 2.0);
    let slope = |i: usize| {
        let h = |p| {
            let c = sloped(p);
            c[i]
        };
        let (o, e) = (Vec3::splat(2.0), 0.5);
        Vec3::new(
            h(o + Vec3::X * e) - h(o),
            h(o + Vec3::Y * e) - h(o),
            h(o + Vec3::Z * e) - h(o),
        ) / e
    };
    let path = |scale: f32| irv_format::PathSamples {
        bands: 3,
        times: (0..5).map(|k| k as f32).collect(),
        positions: (0..5).map(|k| walk(k as f32).to_array()).collect(),
        coefficients: (0..5)
            .flat_map(|k| sloped(walk(k as f32)).map(|c| c * scale))
            .collect(),
        gradients: Some(
            (0..5)
                .flat_map(|_| (0..3).flat_map(|a| (0..27).map(move |i| slope(i)[a] * scale)))
                .collect(),
        ),
    };
    let render_with = |path: Option<irv_format::PathSamples>, path_time| {
        let mut data = volume_data(sloped, |_| false);
        data.path = path;
        let bytes = AlignedBytes::copy_from(&irv_format::to_bytes(&data).unwrap());
        let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
        let r = Renderer::new(&gpu, &vol, &Mesh::default()).unwrap();
        let mut o = Object::sphere(
            walk(2.3) + Vec3::new(0.0, 0.1, -0.1),
            0.5,
            ObjectShading::PerVertex,
        );
        o.path_time = path_time;
        r.render(
            &gpu,
            &vol,
            &FrameSettings {
                mode: Mode::Trilinear,
                ..settings(vec![o])
            },
        )
        .map(|img| img.object_mean(0).unwrap())
    };
    let from_volume = render_with(Some(path(1.0)), None).unwrap();
    let from_path = render_with(Some(path(1.0)), Some(2.3)).unwrap();
    let rel = (from_volume - from_path).abs().max_element() / from_volume.max_element();
    assert!(rel < 2e-3, "volume {from_volume} against path {from_path}");
    // Twice the light on the path: twice the object's brightness, so the path is used.
    let doubled = render_with(Some(path(2.0)), Some(2.3)).unwrap();
    assert!(
        (doubled / from_path - 2.0).abs().max_element() < 1e-2,
        "{doubled} against {from_path}"
    );
    // A volume without path samples says so.
    assert!(matches!(
        render_with(None, Some(1.0)),
        Err(RenderError::BadSettings(_))
    ));
}

/// Tiles lighting `x < 2` and `x >= 2`, from `left` and `right`.
fn halves<'v>(left: &'v Volume<'v>, right: &'v Volume<'v>) -> [Tile<'v>; 2] {
    let split = Vec3::new(2.0, f32::INFINITY, f32::INFINITY);
    [
        Tile {
            volume: left,
            min: Vec3::NEG_INFINITY,
            max: split,
        },
        Tile {
            volume: right,
            min: Vec3::new(2.0, f32::NEG_INFINITY, f32::NEG_INFINITY),
            max: Vec3::INFINITY,
        },
    ]
}

#[test]
fn one_volume_split_into_tiles_renders_the_same_image() {
    let Some(gpu) = gpu() else { return };
    let bytes = volume(sloped, |_| false);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let scene = floor(0.0, Vec3::new(0.8, 0.6, 0.4));
    let whole = Renderer::new(&gpu, &vol, &scene).unwrap();
    let tiles = halves(&vol, &vol);
    let tiled = Renderer::tiled(&gpu, &tiles, &scene).unwrap();
    // Objects on the split: per pixel (shaded by both tiles) and per vertex (from its
    // centre's tile).
    let objects = vec![
        Object::sphere(Vec3::new(2.0, 1.0, 2.5), 0.5, ObjectShading::PerPixel),
        Object::sphere(Vec3::new(2.1, 1.6, 1.5), 0.4, ObjectShading::PerVertex),
    ];
    let slice = Slice {
        axis: 1,
        at: 0.8,
        shows: SliceShows::Irradiance,
        resolution: 16,
    };
    for view in [View::Lit, View::Probes, View::Slice(slice)] {
        let s = FrameSettings {
            view,
            ..settings(objects.clone())
        };
        let a = whole.render(&gpu, &vol, &s).unwrap();
        let b = tiled.render_tiled(&gpu, &tiles, &s).unwrap();
        assert_eq!(a.rgba8, b.rgba8, "{view:?}");
        assert_eq!(a.linear, b.linear, "{view:?}");
    }
    // A frame takes the tiles the renderer was made with.
    assert!(matches!(
        tiled.render(&gpu, &vol, &settings(vec![])),
        Err(RenderError::BadSettings(_))
    ));
}

#[test]
fn each_tile_lights_only_the_scene_in_its_box() {
    let Some(gpu) = gpu() else { return };
    let (red, blue) = (Vec3::new(0.5, 0.0, 0.0), Vec3::new(0.0, 0.0, 0.5));
    let left_bytes = volume(|_| constant(red), |_| false);
    let right_bytes = volume(|_| constant(blue), |_| false);
    let left = Volume::from_bytes(left_bytes.as_bytes()).unwrap();
    let right = Volume::from_bytes(right_bytes.as_bytes()).unwrap();
    let scene = floor(0.0, Vec3::ONE);
    let tiles = halves(&left, &right);
    let r = Renderer::tiled(&gpu, &tiles, &scene).unwrap();
    let objects = vec![
        Object::sphere(Vec3::new(1.0, 1.0, 2.0), 0.3, ObjectShading::PerVertex),
        Object::sphere(Vec3::new(3.0, 1.0, 2.0), 0.3, ObjectShading::PerVertex),
    ];
    let img = r
        .render_tiled(&gpu, &tiles, &settings(objects.clone()))
        .unwrap();
    let whole = Renderer::new(&gpu, &left, &scene).unwrap();
    let reference = whole.render(&gpu, &left, &settings(objects)).unwrap();
    let floor_pixels = |img: &irv_render::Image| {
        img.linear
            .iter()
            .filter(|p| p[3] == 0.0 && p[0] + p[2] > 0.0)
            .count()
    };
    // No floor pixel is lost or lit twice (a mixture would show red and blue).
    assert_eq!(floor_pixels(&img), floor_pixels(&reference));
    let w = img.width as usize;
    let (mut reds, mut blues) = (0, 0);
    for (y, row) in img.linear.chunks_exact(w).enumerate() {
        let (mut last_red, mut first_blue) = (None, None);
        for (x, p) in row.iter().enumerate().filter(|(_, p)| p[3] == 0.0) {
            match (p[0] > 0.0, p[2] > 0.0) {
                (true, false) => {
                    last_red = Some(x);
                    reds += 1;
                }
                (false, true) => {
                    first_blue = first_blue.or(Some(x));
                    blues += 1;
                }
                (false, false) => {}
                (true, true) => panic!("row {y}, column {x}: lit by both tiles: {p:?}"),
            }
        }
        // The camera looks down -z: world x to the right of the image.
        if let (Some(r), Some(b)) = (last_red, first_blue) {
            assert!(r < b, "row {y}: red up to column {r}, blue from {b}");
        }
    }
    assert!(
        reds > 100 && blues > 100,
        "{reds} red, {blues} blue floor pixels"
    );
    // Objects lit per vertex take their centre's tile.
    let (a, b) = (img.object_mean(0).unwrap(), img.object_mean(1).unwrap());
    assert!(a.x > 0.0 && a.z == 0.0, "{a}");
    assert!(b.z > 0.0 && b.x == 0.0, "{b}");
}

#[test]
fn clamped_tone_mapping_shows_exposed_radiance_as_it_is() {
    let Some(gpu) = gpu() else { return };
    let l = Vec3::new(0.5, 0.25, 0.125);
    let bytes = volume(|_| constant(l), |_| false);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let albedo = Vec3::new(0.8, 0.6, 0.4);
    let r = Renderer::new(&gpu, &vol, &floor(0.0, albedo)).unwrap();
    let srgb = |x: f32| {
        let c = if x <= 0.003_130_8 {
            12.92 * x
        } else {
            1.055 * x.powf(1.0 / 2.4) - 0.055
        };
        (c * 255.0).round() as i32
    };
    for (exposure, tone_map) in [
        (1.5, ToneMap::Clamp),
        (6.0, ToneMap::Clamp),
        (1.5, ToneMap::Aces),
    ] {
        let img = r
            .render(
                &gpu,
                &vol,
                &FrameSettings {
                    exposure: Some(exposure),
                    tone_map,
                    ..settings(vec![])
                },
            )
            .unwrap();
        // The floor's exposed radiance, clamped, in sRGB; the ACES curve darkens it.
        let exposed = (albedo * l * exposure).min(Vec3::ONE);
        let expect = [srgb(exposed.x), srgb(exposed.y), srgb(exposed.z)];
        let floor: Vec<[i32; 3]> = img
            .linear
            .iter()
            .zip(img.rgba8.chunks_exact(4))
            .filter(|(p, _)| p[3] == 0.0 && p[0] > 0.0)
            .map(|(_, c)| [c[0] as i32, c[1] as i32, c[2] as i32])
            .collect();
        assert!(floor.len() > 1000);
        for c in floor {
            let off = (0..3).map(|i| (c[i] - expect[i]).abs()).max().unwrap();
            match tone_map {
                ToneMap::Clamp => assert!(off <= 1, "{exposure}: {c:?} vs {expect:?}"),
                ToneMap::Aces => assert!(off > 5, "the curve changes {c:?} from {expect:?}"),
            }
        }
    }
}

#[test]
fn a_sun_lights_what_it_sees_and_leaves_the_volumes_light_in_its_shadow() {
    let Some(gpu) = gpu() else { return };
    let l = Vec3::new(0.5, 0.25, 0.125);
    let bytes = volume(|_| constant(l), |_| false);
    let vol = Volume::from_bytes(bytes.as_bytes()).unwrap();
    let albedo = Vec3::new(0.8, 0.6, 0.4);
    let r = Renderer::new(&gpu, &vol, &floor(0.0, albedo)).unwrap();
    // Slanted towards the camera, so the sphere's shadow falls where the camera sees it.
    let direction = Vec3::new(0.0, -1.0, 1.0).normalize();
    let illuminance = Vec3::new(2.0, 3.0, 4.0);
    let sphere = Object::sphere(Vec3::new(2.0, 1.0, 1.5), 0.5, ObjectShading::PerVertex);
    let frame = |sun| FrameSettings {
        sun,
        ..settings(vec![sphere.clone()])
    };
    let sun = Sun {
        direction,
        illuminance,
    };
    let (lit, unlit) = (
        r.render(&gpu, &vol, &frame(Some(sun))).unwrap(),
        r.render(&gpu, &vol, &frame(None)).unwrap(),
    );
    // A floor pixel reads albedo · (E_volume + E_sun · cos θ) / π in the sun and the
    // volume's light alone in the sphere's shadow; only the filtered edge is between.
    let in_shadow = albedo * l;
    let in_sun = albedo * (l + illuminance * (-direction.y) / std::f32::consts::PI);
    let (mut sunny, mut shaded, mut edge) = (0, 0, 0);
    for p in lit.linear.iter().filter(|p| p[3] == 0.0 && p[0] > 0.0) {
        let got = Vec3::new(p[0], p[1], p[2]);
        if (got - in_sun).abs().max_element() < 1e-3 * in_sun.max_element() {
            sunny += 1;
        } else if (got - in_shadow).abs().max_element() < 1e-4 {
            shaded += 1;
        } else {
            edge += 1;
        }
    }
    assert!(sunny > 1000, "{sunny} sunlit floor pixels");
    assert!(shaded > 30, "{shaded} floor pixels in the sphere's shadow");
    assert!(
        edge < shaded,
        "{edge} pixels on the edge for {shaded} in the shadow"
    );
    // The sphere's top, in the sun (the camera sees it past the sphere's shaded side):
    // brighter than by the volume alone.
    let (a, b) = (lit.object_mean(0).unwrap(), unlit.object_mean(0).unwrap());
    assert!(a.x > b.x * 1.05, "{a} with the sun, {b} without");
    // A sun with no direction is an error, not a black frame.
    let bad = Sun {
        direction: Vec3::ZERO,
        illuminance,
    };
    assert!(matches!(
        r.render(&gpu, &vol, &frame(Some(bad))),
        Err(RenderError::BadSettings(_))
    ));
}
