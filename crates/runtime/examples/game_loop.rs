//! The runtime in a game loop: load a baked volume once, then each frame light a moving
//! object from it. `cargo xtask bake` writes `target/irv/cornell-box.irv`; then
//! `cargo run -p irv-runtime --example game_loop [-- FILE.irv]`.
//!
//! The lines between the README markers are the README's example (`cargo xtask tidy`
//! checks that the two agree).

use irv_format::AlignedBytes;
use irv_runtime::{Cursor, Mode, Volume};
use irv_sh::glam::Vec3;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let file = std::env::args().nth(1);
    let path = std::path::Path::new(file.as_deref().unwrap_or("target/irv/cornell-box.irv"));
    // README start
    let bytes = AlignedBytes::read_file(path)?; // at level load
    let volume = Volume::from_bytes(bytes.as_bytes())?; // validated, then read in place
    let mut cursor = Cursor::default(); // one per moving object
    let (min, max) = volume.bounds();
    for frame in 0..600 {
        let position = min.lerp(max, frame as f32 / 600.0); // where the object is now
        let sh = volume.sample_at_cursor::<9>(&mut cursor, position, Mode::Trilinear);
        let from_above = sh.irradiance(Vec3::Y); // lux on an upward-facing surface
        let lit = volume.object_lighting::<9>(position, Mode::Taylor); // for a mesh
        let shader = lit.constants(); // 29 vec4 a vertex shader reads
        // README end
        if frame % 100 == 0 {
            println!(
                "frame {frame}: at {position}, irradiance from above {from_above}, \
                 {} shader constants",
                size_of_val(&shader) / 16
            );
        }
    }
    Ok(())
}
