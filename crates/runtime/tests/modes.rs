//! The mode registry (`Mode::ALL`, names, parsing, shader numbers) against the WGSL
//! module's own constants.

use irv_runtime::{Mode, RuntimeError};

/// The `IRV_MODE_*` constants the WGSL module ([`irv_runtime::WGSL`]) declares, by name.
fn shader_modes() -> Vec<(String, u32)> {
    irv_runtime::WGSL
        .lines()
        .filter_map(|l| {
            let rest = l.trim().strip_prefix("const IRV_MODE_")?;
            let (name, value) = rest.split_once(": u32 =")?;
            let value = value.trim().trim_end_matches(';').trim_end_matches('u');
            Some((name.to_owned(), value.parse().expect("a number")))
        })
        .collect()
}

/// The shader's constant name for a mode.
fn shader_name(mode: Mode) -> &'static str {
    match mode {
        Mode::Nearest => "NEAREST",
        Mode::Trilinear => "TRILINEAR",
        Mode::InverseDistance => "INVERSE_DISTANCE",
        Mode::Taylor => "TAYLOR",
        Mode::Tricubic => "TRICUBIC",
        other => panic!("{other:?} has no shader name in this test yet"),
    }
}

#[test]
fn every_mode_has_the_shader_number_the_wgsl_module_declares() {
    let shader = shader_modes();
    assert_eq!(shader.len(), Mode::ALL.len(), "{shader:?}");
    for mode in Mode::ALL {
        let declared = shader
            .iter()
            .find(|(n, _)| n == shader_name(mode))
            .unwrap_or_else(|| panic!("no IRV_MODE_{} in the shader", shader_name(mode)));
        assert_eq!(mode.wgsl_index(), declared.1, "{mode:?}");
    }
}

#[test]
fn names_parse_back_and_unknown_names_are_errors() {
    let mut seen = Vec::new();
    assert_eq!(Mode::NAMES, Mode::ALL.map(Mode::name));
    for mode in Mode::ALL {
        assert_eq!(mode.to_string(), mode.name());
        assert_eq!(mode.name().parse::<Mode>().unwrap(), mode);
        assert!(!seen.contains(&mode.name()), "{} twice", mode.name());
        seen.push(mode.name());
    }
    for bad in ["", "Trilinear", "cubic", "trilinear "] {
        match bad.parse::<Mode>() {
            Err(RuntimeError::UnknownMode { name, .. }) => assert_eq!(name, bad),
            other => panic!("{bad:?} gave {other:?}"),
        }
    }
    let message = "bogus".parse::<Mode>().unwrap_err().to_string();
    for mode in Mode::ALL {
        assert!(message.contains(mode.name()), "{message}");
    }
}
