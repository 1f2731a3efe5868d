//! Bytes as a protobuf payload of every Foxglove type tpgp decodes (and, while here, as JSON).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = tpgp_core::mcap::fuzzing::protobuf(data);
    let _ = tpgp_core::mcap::fuzzing::json(data);
});
