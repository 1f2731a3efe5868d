//! Bytes as a rosbag2 sqlite3 database (`.db3`): inspected and read as a demonstration.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = tpgp_core::mcap::fuzzing::sqlite(data);
});
