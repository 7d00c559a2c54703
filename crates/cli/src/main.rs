//! `irv`: the command line of the irv irradiance-volume toolkit.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use irv_runtime::Mode;

mod bake;
mod env_sh;
mod export;
mod query;
mod render;
mod show;
mod tiled;
mod transfer;
#[cfg(feature = "view")]
mod view;
mod volume_cmds;

#[derive(Parser)]
#[command(
    name = "irv",
    version,
    about = "Bake, inspect and query irradiance volumes"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Bake a glTF scene into a volume: an adaptive octree (or a uniform grid) of
    /// path-traced SH probes.
    Bake(bake::BakeArgs),
    /// Brute-force radiance SH at points (`x,y,z` per line), no volume: the ground truth
    /// that baked volumes are measured against.
    Reference(bake::ReferenceArgs),
    /// Bake PRT transfer vectors for a glTF file's meshes (object space, per vertex):
    /// unshadowed, shadowed or interreflected, for lighting moving objects at run time.
    Transfer(transfer::TransferArgs),
    /// Project an environment map into spherical harmonics and print the coefficients.
    EnvSh(EnvShArgs),
    /// Check a volume (or PRT transfer) file completely; prints the verdict and, when
    /// invalid, the error code.
    Validate {
        /// The `.irv` (or `.irvt`) file.
        file: PathBuf,
    },
    /// Sample a volume at points read from a CSV file (`x,y,z` per line).
    Query(QueryArgs),
    /// Convert a volume for an engine: `irv export bevy` writes Bevy's irradiance volume
    /// (a KTX2 texture of ambient cubes) and the transform that places it.
    #[command(subcommand)]
    Export(export::ExportCommand),
    /// Render a baked volume (or a tiled bake's index) lighting its scene to a PNG
    /// (headless): the lit scene, moving objects, and the debug views (probes, cells,
    /// validity, slice).
    Render(render::RenderArgs),
    /// Open a window onto a baked volume lighting its scene: an orbit camera, a moving
    /// object, keys for the debug views and interpolation modes (H lists them).
    #[cfg(feature = "view")]
    View(view::ViewArgs),
    /// Summarise a volume file (samples, levels, bands, encoding, sections, bake
    /// settings) or a PRT transfer file (kind, bands, meshes).
    Info {
        /// The `.irv` (or `.irvt`) file.
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// Arguments of `irv query`.
#[derive(clap::Args)]
struct QueryArgs {
    /// The `.irv` file, or a tiled bake's `.irvset` index (each point read from the tile
    /// that holds it).
    file: PathBuf,
    /// Points, one `x,y,z` per line (blank lines and `#` comments skipped).
    #[arg(long)]
    points: PathBuf,
    /// Normals, one `x,y,z` per line, one per point: adds irradiance to the output.
    #[arg(long)]
    normals: Option<PathBuf>,
    /// Interpolation mode.
    #[arg(long, default_value_t = Mode::Trilinear, value_parser = mode_parser())]
    mode: Mode,
    /// Print JSON: `[{"p": [x,y,z], "sh": [[r,g,b], ...], "irradiance": [r,g,b]}, ...]`.
    #[arg(long)]
    json: bool,
    /// The scene the volume was baked from: adds the direct light of the lights the volume
    /// leaves to the renderer (the sun, by default), with a shadow ray per point, as a
    /// renderer with exact shadows adds it; the rows then compare with `irv reference`.
    #[arg(long)]
    scene: Option<PathBuf>,
}

/// `--mode`: one of the runtime's mode names ([`Mode::ALL`]), listed in `--help`.
pub(crate) fn mode_parser() -> impl clap::builder::TypedValueParser<Value = Mode> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(Mode::NAMES).try_map(|name| name.parse::<Mode>())
}

/// Arguments of `irv env-sh`.
#[derive(clap::Args)]
struct EnvShArgs {
    /// An equirectangular or angular `.hdr`/`.exr`/`.png`, a `.dds`/`.ktx2` cube map, or six
    /// face images in the order +X -X +Y -Y +Z -Z.
    #[arg(required = true, num_args = 1..=6, value_name = "ENV")]
    env: Vec<PathBuf>,
    /// Number of SH bands (3 = L2, 9 coefficients).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=irv_sh::basis::MAX_BANDS as i64))]
    bands: u32,
    /// Output irradiance coefficients (radiance convolved with the clamped cosine).
    #[arg(long)]
    irradiance: bool,
    /// Window applied to the radiance before convolution.
    #[arg(long, value_enum, default_value_t = WindowArg::None)]
    window: WindowArg,
    /// Coefficient convention of the output.
    #[arg(long, value_enum, default_value_t = ConventionArg::Irv)]
    convention: ConventionArg,
    /// How to read a single image.
    #[arg(long, value_enum, default_value_t = LayoutArg::Auto)]
    layout: LayoutArg,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum WindowArg {
    /// Keep every band.
    None,
    /// Hann, reaching zero at the band count.
    Hann,
    /// Lanczos, reaching zero at the band count.
    Lanczos,
    /// One factor per band: the least change that keeps irradiance non-negative.
    Auto,
}

#[derive(Clone, Copy, ValueEnum)]
enum ConventionArg {
    Irv,
    Directx,
    Ramamoorthi,
}

#[derive(Clone, Copy, ValueEnum)]
enum LayoutArg {
    Auto,
    Equirect,
    Angular,
    Cube,
    Faces,
}

/// Restores the default SIGPIPE action, which Rust's runtime sets to ignore: then
/// `irv info V.irv | head` ends quietly when `head` stops reading, as other command-line
/// tools do, instead of panicking on the failed write.
#[cfg(unix)]
fn default_sigpipe() {
    unsafe extern "C" {
        fn signal(signum: i32, handler: usize) -> usize;
    }
    const SIGPIPE: i32 = 13; // Linux, macOS and the BSDs.
    const SIG_DFL: usize = 0;
    // SAFETY: `signal` is the C library's; setting SIGPIPE's action to the default before
    // any thread is started races with nothing.
    unsafe {
        signal(SIGPIPE, SIG_DFL);
    }
}

/// Without a desktop session (`XDG_RUNTIME_DIR` unset: CI, SSH, containers) Mesa's
/// implicit device-selection layer looks for a Wayland display anyway and prints
/// "XDG_RUNTIME_DIR is invalid or not set" on every Vulkan instance, which the baker and
/// the renderer both create. With no display there is nothing for it to select by, so it
/// is switched off (its own `NODEVICE_SELECT` switch), unless the caller set that.
fn quiet_device_select() {
    let session =
        std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| std::path::Path::new(&d).is_dir());
    if !session && std::env::var_os("NODEVICE_SELECT").is_none() {
        // SAFETY: called first thing in `main`, before any thread exists that could read
        // the environment concurrently.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
}

fn main() -> ExitCode {
    #[cfg(unix)]
    default_sigpipe();
    quiet_device_select();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Bake(args) => bake::run_bake(&args),
        Command::Reference(args) => bake::run_reference(&args),
        Command::Transfer(args) => transfer::run(&args),
        Command::EnvSh(args) => env_sh::run(&args),
        Command::Validate { file } => match volume_cmds::validate(&file) {
            Ok(true) => Ok(()),
            Ok(false) => return ExitCode::FAILURE,
            Err(e) => Err(e),
        },
        Command::Info { file, json } => volume_cmds::info(&file, json),
        Command::Query(args) => query::run(&args),
        Command::Export(command) => export::run(&command),
        Command::Render(args) => render::run(&args),
        #[cfg(feature = "view")]
        Command::View(args) => view::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("irv: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn check_paths(paths: &[PathBuf], layout: LayoutArg) -> Result<()> {
    match (paths.len(), layout) {
        (6, LayoutArg::Auto | LayoutArg::Faces) | (1, _) => {}
        (6, _) => bail!("six inputs are cube faces; --layout must be auto or faces"),
        (n, _) => bail!("expected one environment file or six face images, got {n} paths"),
    }
    if paths.len() == 1 && matches!(layout, LayoutArg::Faces) {
        bail!("--layout faces needs six face images (+X -X +Y -Y +Z -Z)");
    }
    for p in paths {
        if !p.exists() {
            bail!("{}: no such file", p.display());
        }
    }
    Ok(())
}
