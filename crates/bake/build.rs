//! Compiles the baker's WGSL compute shaders to SPIR-V with naga (no system shader
//! compiler). Policies are set here explicitly, not left to defaults:
//! - bounds checks `Restrict` for every kind of access: an out-of-range index reads or
//!   writes the last element instead of faulting, so a bad BVH index can corrupt a result
//!   (which the CPU comparison tests catch) but never the device;
//! - `force_loop_bounding`: naga injects a counter into every loop so drivers cannot
//!   assume a loop terminates and miscompile it; the shaders' own loops are bounded
//!   anyway (traversal stack depth, bounce count, texel counts).

use std::path::PathBuf;

/// Each kernel and the files in `shaders/` it is made of, concatenated in order (WGSL has
/// no includes; the BVH code is written once and shared).
const SHADERS: &[(&str, &[&str])] = &[
    ("bake_trace", &["bake_bvh.wgsl", "bake_trace.wgsl"]),
    (
        "bake_probe",
        &["bake_bvh.wgsl", "bake_rays.wgsl", "bake_probe.wgsl"],
    ),
    ("bake_project", &["bake_rays.wgsl", "bake_project.wgsl"]),
];

fn main() {
    let shaders = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap()).join("../../shaders");
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    for (name, parts) in SHADERS {
        let mut source = String::new();
        for part in *parts {
            let file = shaders.join(part);
            println!("cargo:rerun-if-changed={}", file.display());
            source += &std::fs::read_to_string(&file)
                .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        }
        // Errors name the kernel; line numbers count through the concatenation.
        let path = shaders.join(format!("{name} ({})", parts.join(" + ")));
        let module = naga::front::wgsl::parse_str(&source).unwrap_or_else(|e| {
            panic!(
                "{}",
                e.emit_to_string_with_path(&source, &path.display().to_string())
            )
        });
        let info = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .unwrap_or_else(|e| {
            panic!(
                "{}",
                e.emit_to_string_with_path(&source, &path.display().to_string())
            )
        });
        let policy = naga::proc::BoundsCheckPolicy::Restrict;
        let options = naga::back::spv::Options {
            // SPIR-V 1.3: Vulkan 1.1, which lavapipe and every desktop driver provide.
            lang_version: (1, 3),
            bounds_check_policies: naga::proc::BoundsCheckPolicies {
                index: policy,
                buffer: policy,
                image_load: policy,
                binding_array: policy,
            },
            force_loop_bounding: true,
            ..Default::default()
        };
        let pipeline = naga::back::spv::PipelineOptions {
            shader_stage: naga::ShaderStage::Compute,
            entry_point: "main".into(),
        };
        let words = naga::back::spv::write_vec(&module, &info, &options, Some(&pipeline))
            .unwrap_or_else(|e| panic!("{}: SPIR-V output failed: {e}", path.display()));
        let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
        std::fs::write(out.join(format!("{name}.spv")), bytes).expect("writing SPIR-V");
    }
}
