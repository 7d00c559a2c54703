//! `irv env-sh`: environment map → SH coefficients.

use anyhow::Result;
use irv_sh::env::{self, EnvLayout, EnvMap};
use irv_sh::glam::Vec3;
use irv_sh::{Convention, Window};
use serde::Serialize;

use crate::{ConventionArg, EnvShArgs, LayoutArg, WindowArg, check_paths};

#[derive(Serialize)]
struct Output {
    bands: u32,
    convention: &'static str,
    kind: &'static str,
    coefficients: Vec<[f32; 3]>,
    window: &'static str,
    /// Minimum irradiance over the sphere after windowing (only for `--window auto`).
    #[serde(skip_serializing_if = "Option::is_none")]
    min_irradiance: Option<f32>,
}

pub(crate) fn run(args: &EnvShArgs) -> Result<()> {
    check_paths(&args.env, args.layout)?;
    let map: EnvMap = if args.env.len() == 6 {
        let paths: [std::path::PathBuf; 6] = std::array::from_fn(|i| args.env[i].clone());
        env::load_faces(&paths)?
    } else {
        let layout = match args.layout {
            LayoutArg::Auto | LayoutArg::Faces => EnvLayout::Auto,
            LayoutArg::Equirect => EnvLayout::Equirect,
            LayoutArg::Angular => EnvLayout::Angular,
            LayoutArg::Cube => EnvLayout::Cube,
        };
        env::load(&args.env[0], layout)?
    };
    let bands = args.bands as usize;
    let radiance = map.project(bands)?;
    let mut coeffs: Vec<Vec3> = radiance.into_coeffs();
    let mut min_irradiance = None;
    let window = match args.window {
        WindowArg::None => Window::None,
        WindowArg::Hann => Window::hann(bands),
        WindowArg::Lanczos => Window::lanczos(bands),
        WindowArg::Auto => {
            let auto = irv_sh::window::auto_window(&coeffs)?;
            min_irradiance = Some(auto.min_after);
            let factors: Vec<String> = (0..bands)
                .map(|l| format!("{:.4}", auto.window.factor(l)))
                .collect();
            eprintln!(
                "irv: auto window, band factors [{}]: minimum irradiance {:.6} before, {:.6} after",
                factors.join(", "),
                auto.min_before,
                auto.min_after
            );
            auto.window
        }
    };
    window.apply(&mut coeffs);
    if args.irradiance {
        irv_sh::convolve::convolve_clamped_cosine(&mut coeffs);
    }
    let convention = match args.convention {
        ConventionArg::Irv => Convention::Irv,
        ConventionArg::Directx => Convention::DirectX,
        ConventionArg::Ramamoorthi => Convention::RamamoorthiHanrahan,
    };
    convention.from_irv(&mut coeffs);
    let out = Output {
        bands: args.bands,
        convention: convention.name(),
        kind: if args.irradiance {
            "irradiance"
        } else {
            "radiance"
        },
        coefficients: coeffs.iter().map(|c| c.to_array()).collect(),
        window: match args.window {
            WindowArg::None => "none",
            WindowArg::Hann => "hann",
            WindowArg::Lanczos => "lanczos",
            WindowArg::Auto => "auto",
        },
        min_irradiance,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "{} SH, {} bands, {} convention, from {} texels",
            out.kind,
            out.bands,
            out.convention,
            map.texel_count()
        );
        println!("{:>3} {:>4} {:>12} {:>12} {:>12}", "l", "m", "r", "g", "b");
        for (i, c) in out.coefficients.iter().enumerate() {
            let l = (i as f64).sqrt() as usize;
            let m = i as i64 - (l * (l + 1)) as i64;
            println!("{l:>3} {m:>4} {:>12.6} {:>12.6} {:>12.6}", c[0], c[1], c[2]);
        }
    }
    Ok(())
}
