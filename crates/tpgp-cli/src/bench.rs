//! `tpgp bench`: read throughput of a large log, and the real-time step (`bench_step.rs`).

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};

use crate::bench_step::BenchStepArgs;
use serde_json::json;
use tpgp_core::Pose;
use tpgp_core::mcap::{
    POSE_STAMPED_SCHEMA, ReadOptions, TF_MESSAGE_SCHEMA, encode_pose_stamped, encode_tf_message,
    expand_inputs, inspect, read_demonstration,
};

/// Benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Read throughput: a 60 s, 1 kHz PoseStamped log with 50 MB of unrelated messages.
    Read(BenchReadArgs),
    /// Latency of the allocation-free policy step (p50, p99, max).
    Step(BenchStepArgs),
    /// The paper's section V experiments on the synthetic tasks: results.md and figures.
    Paper(crate::bench_paper::BenchPaperArgs),
    /// Adding a demonstration to a model (train --from) against training from scratch.
    Incremental(crate::bench_incremental::BenchIncrementalArgs),
    /// Learning curves: the suggested next demonstration against a random one.
    Active(crate::bench_active::BenchActiveArgs),
}

/// File layouts of the read benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Layout {
    /// zstd-compressed chunks (the common recorder default).
    Zstd,
    /// Uncompressed chunks.
    Uncompressed,
    /// No chunks, no index (rosbag2 "fastwrite").
    Unchunked,
}

/// Arguments of `tpgp bench read`.
#[derive(Debug, Args)]
pub struct BenchReadArgs {
    /// Layouts to measure (default: all).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub layout: Vec<Layout>,
    /// Seconds of trajectory at 1 kHz.
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Megabytes (1e6 bytes) of unrelated messages mixed in.
    #[arg(long, default_value_t = 50.0)]
    pub extra_mb: f64,
    /// Timed reads per layout; the best is reported.
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Keep the generated files in this directory instead of a temporary one.
    #[arg(long, value_name = "DIR")]
    pub keep: Option<PathBuf>,
}

/// Run a benchmark.
pub fn run(which: &BenchCommand) -> anyhow::Result<()> {
    match which {
        BenchCommand::Read(a) => read(a),
        BenchCommand::Step(a) => crate::bench_step::run(a),
        BenchCommand::Paper(a) => crate::bench_paper::run(a),
        BenchCommand::Incremental(a) => crate::bench_incremental::run(a),
        BenchCommand::Active(a) => crate::bench_active::run(a),
    }
}

/// Deterministic incompressible bytes (like JPEG images), xorshift64.
fn noise(state: &mut u64, out: &mut [u8]) {
    for chunk in out.chunks_mut(8) {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        let b = state.to_le_bytes();
        chunk.copy_from_slice(&b[..chunk.len()]);
    }
}

/// Write the benchmark log: `/pose` at 1 kHz, `/tf_static` with two frames, and unrelated
/// `/camera/image` (100 kB each) and `/imu` (1 kHz, 32 B) messages making up `extra_bytes`.
fn write_log(path: &Path, layout: Layout, seconds: f64, extra_bytes: f64) -> anyhow::Result<u64> {
    let file = std::fs::File::create(path)
        .with_context(|| format!("{}: cannot create", path.display()))?;
    let mut o = mcap::WriteOptions::new();
    o = match layout {
        Layout::Zstd => o.compression(Some(mcap::Compression::Zstd)),
        Layout::Uncompressed => o.compression(None),
        Layout::Unchunked => o.use_chunks(false).compression(None).emit_message_indexes(false),
    };
    let mut w = o.create(BufWriter::new(file))?;
    let none = BTreeMap::new();
    let ps =
        w.add_schema("geometry_msgs/msg/PoseStamped", "ros2msg", POSE_STAMPED_SCHEMA.as_bytes())?;
    let pose = w.add_channel(ps, "/pose", "cdr", &none)?;
    let tf = w.add_schema("tf2_msgs/msg/TFMessage", "ros2msg", TF_MESSAGE_SCHEMA.as_bytes())?;
    let tf = w.add_channel(tf, "/tf_static", "cdr", &none)?;
    let img = w.add_schema("sensor_msgs/msg/CompressedImage", "ros2msg", b"")?;
    let img = w.add_channel(img, "/camera/image/compressed", "cdr", &none)?;
    let imu = w.add_schema("sensor_msgs/msg/Imu", "ros2msg", b"")?;
    let imu = w.add_channel(imu, "/imu", "cdr", &none)?;
    let t0: i64 = 1_700_000_000_000_000_000;
    let n = (seconds * 1000.0).round().max(1.0) as usize;
    let imu_bytes = 32usize;
    let image_bytes = 100_000usize;
    let images =
        ((extra_bytes - (n * imu_bytes) as f64) / image_bytes as f64).max(0.0).round() as usize;
    let frames = vec![
        ("frame1".to_string(), Pose::planar(1.0, 2.0, 0.3)?),
        ("frame2".to_string(), Pose::planar(-2.0, 1.0, -1.0)?),
    ];
    let mut seq = 0u32;
    let mut put = |w: &mut mcap::Writer<_>, ch: u16, ns: i64, data: &[u8]| -> anyhow::Result<()> {
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: seq,
            log_time: ns as u64,
            publish_time: ns as u64,
        };
        seq = seq.wrapping_add(1);
        w.write_to_known_channel(&header, data)?;
        Ok(())
    };
    put(&mut w, tf, t0, &encode_tf_message(t0, "world", &frames))?;
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut image = vec![0u8; image_bytes];
    let mut small = vec![0u8; imu_bytes];
    let mut next_image = 0usize;
    for i in 0..n {
        let ns = t0 + i as i64 * 1_000_000;
        let s = i as f64 / n as f64;
        let p = [5.0 * s, (6.0 * s).sin(), 0.0];
        put(&mut w, pose, ns, &encode_pose_stamped(ns, "world", p, [0.0, 0.0, 0.0, 1.0]))?;
        noise(&mut state, &mut small);
        put(&mut w, imu, ns, &small)?;
        while next_image < images && next_image * n <= i * images {
            noise(&mut state, &mut image);
            put(&mut w, img, ns, &image)?;
            next_image += 1;
        }
    }
    w.finish()?;
    let file = w.into_inner().into_inner().map_err(|e| e.into_error())?;
    file.sync_all()?;
    Ok(std::fs::metadata(path)?.len())
}

fn best_of(repeat: usize, mut f: impl FnMut() -> anyhow::Result<()>) -> anyhow::Result<f64> {
    let mut best = f64::INFINITY;
    for _ in 0..repeat.max(1) {
        let t = Instant::now();
        f()?;
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok(best)
}

fn read(args: &BenchReadArgs) -> anyhow::Result<()> {
    let layouts = if args.layout.is_empty() {
        vec![Layout::Zstd, Layout::Uncompressed, Layout::Unchunked]
    } else {
        args.layout.clone()
    };
    let tmp = tempfile::tempdir()?;
    let dir = match &args.keep {
        Some(d) => {
            std::fs::create_dir_all(d)
                .with_context(|| format!("{}: cannot create", d.display()))?;
            d.clone()
        }
        None => tmp.path().to_path_buf(),
    };
    let mut results = Vec::new();
    for layout in layouts {
        let name = format!("{layout:?}").to_lowercase();
        let path = dir.join(format!("bench_{name}.mcap"));
        let bytes = write_log(&path, layout, args.seconds, args.extra_mb * 1e6)?;
        let mut samples = 0;
        let read_s = best_of(args.repeat, || {
            let r = read_demonstration(&path, &ReadOptions::default())?;
            samples = r.demo.len();
            Ok(())
        })?;
        let source = expand_inputs(std::slice::from_ref(&path))?.remove(0);
        let mut messages = 0;
        let scan_s = best_of(args.repeat, || {
            messages = inspect(&source)?.messages();
            Ok(())
        })?;
        results.push(json!({
            "layout": name,
            "file_bytes": bytes,
            "messages": messages,
            "trajectory_samples": samples,
            "read_seconds": read_s,
            "read_mb_per_s": bytes as f64 / 1e6 / read_s,
            "scan_seconds": scan_s,
            "scan_mb_per_s": bytes as f64 / 1e6 / scan_s,
        }));
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({"bench": "read", "results": results}))?
        );
        return Ok(());
    }
    println!(
        "read benchmark: {} s of /pose at 1 kHz + {} MB unrelated messages (best of {})",
        args.seconds, args.extra_mb, args.repeat
    );
    println!(
        "{:<13} {:>10} {:>9} {:>10} {:>10} {:>13}",
        "layout", "MB", "messages", "read s", "read MB/s", "scan-only MB/s"
    );
    for r in &results {
        println!(
            "{:<13} {:>10.1} {:>9} {:>10.4} {:>10.0} {:>13.0}",
            r["layout"].as_str().unwrap_or(""),
            r["file_bytes"].as_f64().unwrap_or(0.0) / 1e6,
            r["messages"],
            r["read_seconds"].as_f64().unwrap_or(0.0),
            r["read_mb_per_s"].as_f64().unwrap_or(0.0),
            r["scan_mb_per_s"].as_f64().unwrap_or(0.0),
        );
    }
    Ok(())
}
