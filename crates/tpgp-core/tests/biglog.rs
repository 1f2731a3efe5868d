//! A large log of mostly unrelated-topic messages (camera-sized payloads, zstd chunks) with a
//! small demonstration in it is read in bounded memory: the peak heap while reading stays a
//! small constant, whatever the file size.
//!
//! `TPGP_BIG_LOG_MB` sets the file size (default 100). The log goes to a temporary directory
//! (or `TPGP_BIG_LOG_DIR`) and is deleted afterwards unless `TPGP_BIG_LOG_KEEP=1`, which is how
//! the 1 GB figure is measured on the binary by hand:
//! `TPGP_BIG_LOG_MB=1000 TPGP_BIG_LOG_DIR=/tmp TPGP_BIG_LOG_KEEP=1 cargo test -p tpgp-core
//! --test biglog -- --nocapture`, then `/usr/bin/time -v tpgp inspect /tmp/big.mcap`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use tpgp_core::Pose;
use tpgp_core::mcap::{
    POSE_STAMPED_SCHEMA, ReadOptions, TF_MESSAGE_SCHEMA, encode_pose_stamped, encode_tf_message,
    expand_inputs, inspect, read_demonstration,
};

/// The system allocator, tracking live and peak heap bytes of the whole process.
struct PeakHeap;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

fn grew(by: usize) {
    let now = LIVE.fetch_add(by, Ordering::Relaxed) + by;
    PEAK.fetch_max(now, Ordering::Relaxed);
}

// SAFETY: every call is forwarded unchanged to the system allocator; the bookkeeping is two
// atomics, which neither allocate nor panic.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for PeakHeap {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: same contract as ours.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            grew(layout.size());
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: same contract as ours.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: same contract as ours.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
            grew(new_size);
        }
        p
    }
}

#[global_allocator]
static ALLOCATOR: PeakHeap = PeakHeap;

/// Peak heap above the starting level while `f` runs.
fn peak_heap<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let base = LIVE.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let out = f();
    (out, PEAK.load(Ordering::Relaxed).saturating_sub(base))
}

const SAMPLES: usize = 200;
const IMAGE_BYTES: usize = 256 << 10;

/// Write `mb` MB: a `/camera` channel of incompressible 256 KiB payloads, with the samples of
/// a 200-sample trajectory on `/pose` spread through it and the frames on `/tf_static`.
fn write_log(path: &Path, mb: usize) -> usize {
    let file = std::fs::File::create(path).expect("create log");
    let options = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(1)
        .chunk_size(Some(4 << 20));
    let mut w = options.create(BufWriter::new(file)).expect("writer");
    let none = BTreeMap::new();
    let pose_schema =
        w.add_schema("geometry_msgs/msg/PoseStamped", "ros2msg", POSE_STAMPED_SCHEMA.as_bytes());
    let tf_schema = w.add_schema("tf2_msgs/msg/TFMessage", "ros2msg", TF_MESSAGE_SCHEMA.as_bytes());
    let image_schema = w.add_schema("sensor_msgs/msg/Image", "ros2msg", b"uint8[] data");
    let pose = w.add_channel(pose_schema.expect("schema"), "/pose", "cdr", &none).expect("ch");
    let tf = w.add_channel(tf_schema.expect("schema"), "/tf_static", "cdr", &none).expect("ch");
    let camera = w.add_channel(image_schema.expect("schema"), "/camera", "cdr", &none).expect("ch");
    let t0: u64 = 1_000_000_000;
    let put = |w: &mut mcap::Writer<_>, channel, seq: u32, t: u64, data: &[u8]| {
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: seq,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&header, data).expect("write message");
    };
    let frames = [
        ("a".to_string(), Pose::planar(1.0, 2.0, 0.3).expect("pose")),
        ("b".to_string(), Pose::planar(-1.0, 0.5, 1.0).expect("pose")),
    ];
    put(&mut w, tf, 0, t0, &encode_tf_message(t0 as i64, "world", &frames));
    let images = (mb << 20) / IMAGE_BYTES;
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    let mut image = vec![0u8; IMAGE_BYTES];
    let mut samples = 0;
    for i in 0..images.max(SAMPLES) {
        let t = t0 + i as u64 * 1_000_000;
        if i < images {
            // xorshift bytes: zstd cannot shrink them, so the file is as big as asked.
            for chunk in image.chunks_exact_mut(8) {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                chunk.copy_from_slice(&state.to_le_bytes());
            }
            put(&mut w, camera, i as u32, t, &image);
        }
        // The trajectory's samples spread evenly over the whole log.
        if samples < SAMPLES && i * SAMPLES >= samples * images.max(SAMPLES) {
            let x = samples as f64 * 0.01;
            let payload =
                encode_pose_stamped(t as i64, "world", [x, x.sin(), 0.0], [0.0, 0.0, 0.0, 1.0]);
            put(&mut w, pose, samples as u32, t, &payload);
            samples += 1;
        }
    }
    w.finish().expect("finish");
    images
}

#[test]
fn large_unrelated_log_reads_in_bounded_memory() {
    let mb: usize =
        std::env::var("TPGP_BIG_LOG_MB").ok().and_then(|v| v.parse().ok()).unwrap_or(100);
    let keep = std::env::var("TPGP_BIG_LOG_KEEP").is_ok_and(|v| v == "1");
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = std::env::var_os("TPGP_BIG_LOG_DIR")
        .map_or_else(|| tmp.path().to_path_buf(), PathBuf::from);
    let path = dir.join("big.mcap");
    let images = write_log(&path, mb);
    let bytes = std::fs::metadata(&path).expect("log").len();
    assert!(bytes >= (mb as u64) << 20, "log is {bytes} bytes, asked for {mb} MB");

    let (recording, read_peak) = peak_heap(|| read_demonstration(&path, &ReadOptions::default()));
    let recording = recording.expect("the demonstration reads");
    assert_eq!(recording.demo.len(), SAMPLES);
    assert_eq!(recording.frame_names, ["a", "b"]);
    assert_eq!(recording.trajectory_topic, "/pose");

    let source = expand_inputs(std::slice::from_ref(&path)).expect("source").remove(0);
    let (inventory, inspect_peak) = peak_heap(|| inspect(&source));
    let inventory = inventory.expect("inspect");
    assert_eq!(inventory.messages(), (images + SAMPLES + 1) as u64);
    assert_eq!(inventory.bytes, bytes);

    println!(
        "{:.0} MB log ({images} images of 256 KiB, {SAMPLES} poses): peak heap reading {:.1} MiB, inspecting {:.1} MiB",
        bytes as f64 / 1e6,
        read_peak as f64 / (1 << 20) as f64,
        inspect_peak as f64 / (1 << 20) as f64
    );
    // At most a chunk and its records in flight, whatever the file size (reading the whole
    // file into memory, as the reader once did, would take `bytes`).
    for (what, peak) in [("read", read_peak), ("inspect", inspect_peak)] {
        assert!(peak < 24 << 20, "{what}: peak heap {peak} bytes for a {bytes}-byte log");
    }
    if keep {
        println!("kept {}", path.display());
    } else {
        std::fs::remove_file(&path).expect("delete the log");
    }
}
