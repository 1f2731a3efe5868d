//! A ros2msg definition, a NUL byte, then a CDR payload: the definition parser and the
//! schema-driven decoder on arbitrary types and bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = tpgp_core::mcap::fuzzing::cdr_schema(data);
});
