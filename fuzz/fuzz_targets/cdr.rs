//! Bytes as a CDR payload of every ROS 2 type tpgp decodes.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = tpgp_core::mcap::fuzzing::cdr(data);
});
