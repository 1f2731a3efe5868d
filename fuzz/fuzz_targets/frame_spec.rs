//! Bytes as the CLI's `--frame` and `--start` values.
#![no_main]

use libfuzzer_sys::fuzz_target;

// The parser lives in the `tpgp` binary; compiling its file here fuzzes the very same code
// without building the CLI's plotting and terminal dependencies under instrumentation.
#[path = "../../crates/tpgp-cli/src/frame_spec.rs"]
#[allow(dead_code)]
mod frame_spec;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(f) = frame_spec::parse_frame(text) {
        assert!(f.pose.translation.iter().all(|v| v.is_finite()), "{text:?}");
        assert!(!f.name.is_empty());
    }
    if let Ok(p) = frame_spec::parse_start(text) {
        assert!(p.iter().all(|v| v.is_finite()), "{text:?}");
    }
});
