//! `irv transfer`: per-vertex PRT transfer vectors of a glTF file's meshes.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use irv_bake::BakeError;
use irv_bake::control::{BakeControl, Progress};
use irv_bake::prt::{MAX_TRANSFER_BANDS, TransferSettings, bake_transfer};
use irv_format::TransferKind;

use crate::bake::{ProgressPrinter, interrupt_flag, write_atomically};

/// Arguments of `irv transfer`.
#[derive(clap::Args)]
pub(crate) struct TransferArgs {
    /// The glTF (`.gltf` or `.glb`) whose meshes get transfer vectors, each in its own
    /// object space (node transforms are not applied).
    mesh: PathBuf,
    /// Output `.irvt` file.
    #[arg(short, long)]
    output: PathBuf,
    /// SH bands (3 = L2, 9 coefficients; up to 6 = L5).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=MAX_TRANSFER_BANDS as i64))]
    bands: u32,
    /// What the transfer accounts for.
    #[arg(long, value_enum, default_value_t = KindArg::Interreflected)]
    kind: KindArg,
    /// Bounces of interreflection (interreflected only).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=16))]
    bounces: u32,
    /// Rays per vertex (shadowed and interreflected).
    #[arg(long, default_value_t = 512)]
    rays: u32,
    /// Seed of the ray directions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// No progress line.
    #[arg(long)]
    quiet: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum KindArg {
    Unshadowed,
    Shadowed,
    Interreflected,
}

pub(crate) fn run(args: &TransferArgs) -> Result<()> {
    let t = Instant::now();
    // The loader's errors name the file.
    let meshes = irv_bake::load_object_meshes(&args.mesh)?;
    let kind = match args.kind {
        KindArg::Unshadowed => TransferKind::Unshadowed,
        KindArg::Shadowed => TransferKind::Shadowed,
        KindArg::Interreflected => TransferKind::Interreflected,
    };
    let settings = TransferSettings {
        bands: args.bands,
        kind,
        bounces: args.bounces,
        rays: args.rays,
        seed: args.seed,
    };
    let vertices: usize = meshes.iter().map(|m| m.positions.len()).sum();
    eprintln!(
        "{} meshes, {vertices} vertices; {} transfer, L{}{}",
        meshes.len(),
        kind.name(),
        args.bands - 1,
        match kind {
            TransferKind::Unshadowed => String::new(),
            TransferKind::Shadowed => format!(", {} rays", args.rays),
            _ => format!(", {} rays, {} bounces", args.rays, args.bounces),
        }
    );
    let cancel = interrupt_flag();
    let printer = ProgressPrinter::new(std::io::stderr().is_terminal(), args.quiet);
    let report = |p: Progress| printer.report(p);
    let control = BakeControl {
        threads: args.threads,
        progress: Some(&report),
        cancel: Some(&cancel),
    };
    let bake = match bake_transfer(&meshes, &settings, control) {
        Err(BakeError::Cancelled) => bail!("cancelled: nothing was written"),
        r => r?,
    };
    let bytes = irv_format::transfer_to_bytes(&bake.data).context("encoding the transfer file")?;
    write_atomically(&args.output, &bytes)?;
    let secs = t.elapsed().as_secs_f64();
    println!("wrote {} ({} bytes)", args.output.display(), bytes.len());
    println!(
        "{} vertices, {} rays ({:.1} % blocked in the first pass), {:.2} s ({:.1} µs per vertex)",
        bake.vertices,
        bake.rays_traced,
        100.0 * bake.blocked_fraction,
        secs,
        1e6 * secs / bake.vertices.max(1) as f64
    );
    Ok(())
}
