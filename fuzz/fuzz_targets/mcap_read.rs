//! Bytes as a `.mcap` file: list it and read it as a demonstration. Errors are fine; a
//! panic, abort, hang or runaway allocation is a finding.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use tpgp_core::mcap::{ReadLimits, ReadOptions, inspect_bytes, read_demonstration_bytes};

fuzz_target!(|data: &[u8]| {
    let name = Path::new("fuzz.mcap");
    let _ = inspect_bytes(data, name);
    // Small limits: a corrupt length must fail on the limit, not exhaust the fuzzer's memory.
    let limits =
        ReadLimits { max_samples: 100_000, max_messages: 100_000, max_record_bytes: 16 << 20 };
    let options = ReadOptions { limits, ..ReadOptions::default() };
    let _ = read_demonstration_bytes(data, name, &options);
});
