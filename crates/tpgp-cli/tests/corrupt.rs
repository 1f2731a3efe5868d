//! Corrupted-input battery: real MCAP files and a real model file, damaged by seeded bit flips
//! and truncations, 1,000 cases of each kind per file type.
//!
//! Every case goes through the library (under `catch_unwind`: an error with a message, or a
//! valid result, never a panic) and through the `tpgp` binary (`inspect` on every MCAP case,
//! `train` on every 10th, `rollout` on every model case): exit status 0 with valid output, or
//! 1 / 2 with an `error:` message on stderr; never a signal, never "panicked".
//!
//! `TPGP_CORRUPT_CASES` changes the number of cases per kind (default 1,000).

mod support;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::process::Output;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use support::{root, tpgp, tpgp_bin};
use tpgp_core::Pose;
use tpgp_core::mcap::{ReadOptions, inspect_bytes, read_demonstration_bytes};
use tpgp_core::model::Model;
use tpgp_core::policy::Vector3;
use tpgp_core::rollout::{RolloutOptions, rollout};

/// The system allocator, noting the largest single request of each thread: a corrupt length
/// field that is believed shows up as one huge request, long before memory runs out.
struct LargestRequest;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: every call is forwarded unchanged to the system allocator; the bookkeeping only
// touches a const-initialised thread-local `Cell`, which neither allocates nor panics.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for LargestRequest {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = LARGEST.try_with(|l| l.set(l.get().max(layout.size())));
        // SAFETY: same contract as ours.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as ours.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = LARGEST.try_with(|l| l.set(l.get().max(new_size)));
        // SAFETY: same contract as ours.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: LargestRequest = LargestRequest;

/// Run `f`, returning its result and the largest single allocation it asked for.
fn largest_request<T>(f: impl FnOnce() -> T) -> (T, usize) {
    LARGEST.with(|l| l.set(0));
    let out = f();
    (out, LARGEST.with(Cell::get))
}

/// Real recordings of every encoding and layout the reader takes (the list is shared with the
/// Python corruption test).
const MCAP_LIST: &str = include_str!("../../../tests/corrupt-inputs.txt");

fn mcap_files() -> Vec<&'static str> {
    MCAP_LIST.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')).collect()
}
const MODEL_FILE: &str = "tests/golden/model-v1.json";
/// Train through the binary on every this many MCAP cases (training is the slow command).
const TRAIN_EVERY: usize = 10;

#[derive(Debug, Clone, Copy)]
enum Kind {
    /// One to three bits flipped at seeded positions.
    BitFlip,
    /// Cut at a seeded length shorter than the file.
    Truncate,
}

fn cases() -> usize {
    std::env::var("TPGP_CORRUPT_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(1000)
}

/// Case `i` of `kind` applied to `bytes`: deterministic in (kind, i).
fn corrupt(bytes: &[u8], kind: Kind, i: usize) -> Vec<u8> {
    let seed = match kind {
        Kind::BitFlip => 0x0f11_0000,
        Kind::Truncate => 0x0c07_0000,
    } + i as u64;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    match kind {
        Kind::BitFlip => {
            let mut out = bytes.to_vec();
            for _ in 0..rng.random_range(1..=3) {
                let at = rng.random_range(0..out.len());
                out[at] ^= 1 << rng.random_range(0..8);
            }
            out
        }
        Kind::Truncate => bytes[..rng.random_range(0..bytes.len())].to_vec(),
    }
}

fn read(rel: &str) -> Vec<u8> {
    std::fs::read(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// The CLI's contract on hostile input; returns the exit code.
fn check_exit(what: &str, out: &Output) -> i32 {
    let stderr = String::from_utf8_lossy(&out.stderr);
    let Some(code) = out.status.code() else {
        panic!("{what}: killed by a signal ({:?}); stderr: {stderr}", out.status);
    };
    assert!(!stderr.contains("panicked"), "{what}: panicked: {stderr}");
    match code {
        0 => {}
        1 | 2 => assert!(
            stderr.contains("error: ") && stderr.trim().len() > "error: ".len(),
            "{what}: exit {code} without a message: {stderr}"
        ),
        _ => panic!("{what}: exit status {code}; stderr: {stderr}"),
    }
    code
}

/// Library: listing and reading either fail with a message or give a valid demonstration.
fn check_mcap_library(what: &str, bytes: &[u8]) -> bool {
    let name = Path::new("corrupt.mcap");
    let result = catch_unwind(AssertUnwindSafe(|| {
        if let Err(e) = inspect_bytes(bytes, name) {
            assert!(!e.to_string().is_empty());
        }
        read_demonstration_bytes(bytes, name, &ReadOptions::default())
    }));
    match result {
        Err(_) => panic!("{what}: the reader panicked"),
        Ok(Err(e)) => {
            let m = e.to_string();
            assert!(m.starts_with("corrupt.mcap: ") || m.contains("corrupt.mcap"), "{what}: {m}");
            false
        }
        Ok(Ok(r)) => {
            let d = &r.demo;
            assert!(!d.is_empty(), "{what}");
            assert!(d.positions().iter().all(|p| p.iter().all(|v| v.is_finite())), "{what}");
            assert!(d.times().windows(2).all(|w| w[0] < w[1]), "{what}: times not increasing");
            true
        }
    }
}

fn mcap_battery(kind: Kind) {
    let n = cases();
    let dir = tempfile::tempdir().expect("tempdir");
    let config = dir.path().join("tiny.json");
    // Training settings that keep one run short: the battery tests robustness, not accuracy.
    std::fs::write(
        &config,
        r#"{"phi_grid": 20, "gp": {"inducing": 5, "max_iter": 3},
            "classifier": {"inducing": 4, "max_iter": 3}, "split": {"cross_fit": {"folds": 2}}}"#,
    )
    .expect("write config");
    let originals: Vec<(PathBuf, Vec<u8>)> =
        mcap_files().into_iter().map(|f| (root().join(f), read(f))).collect();
    let input = dir.path().join("corrupt.mcap");
    let model = dir.path().join("m.json");
    let (mut lib_ok, mut cli_ok, mut trained) = (0, 0, 0);
    tpgp_bin(); // built (once) before the clock starts
    let clock = std::time::Instant::now();
    for i in 0..n {
        let (original, bytes) = &originals[i % originals.len()];
        let damaged = corrupt(bytes, kind, i);
        let what = format!("{kind:?} case {i} of {}", original.display());
        lib_ok += usize::from(check_mcap_library(&what, &damaged));

        std::fs::write(&input, &damaged).expect("write case");
        let out = tpgp(dir.path(), &["inspect", s(&input)]);
        if check_exit(&format!("inspect, {what}"), &out) == 0 {
            cli_ok += 1;
            assert!(String::from_utf8_lossy(&out.stdout).contains("trajectory: "), "{what}");
        }
        if i % TRAIN_EVERY == 0 {
            let _ = std::fs::remove_file(&model);
            // With the undamaged file beside it: training needs two demonstrations.
            let args =
                ["-q", "train", s(&input), s(original), "--config", s(&config), "-o", s(&model)];
            let out = tpgp(dir.path(), &args);
            if check_exit(&format!("train, {what}"), &out) == 0 {
                trained += 1;
                Model::load(&model).unwrap_or_else(|e| panic!("train, {what}: wrote {e}"));
            } else {
                assert!(!model.exists(), "train, {what}: failed but left a model file");
            }
        }
    }
    println!(
        "{kind:?}: {n} MCAP cases in {:.1} s; library read {lib_ok} as valid, inspect {cli_ok}, train {trained} of {}",
        clock.elapsed().as_secs_f64(),
        n.div_ceil(TRAIN_EVERY)
    );
}

fn model_battery(kind: Kind) {
    let n = cases();
    let dir = tempfile::tempdir().expect("tempdir");
    let bytes = read(MODEL_FILE);
    let path = dir.path().join("corrupt.json");
    let out_csv = dir.path().join("r.csv");
    let frames = [
        Pose::planar(5.1, 4.76, -0.25).expect("pose"),
        Pose::planar(1.8, 8.23, 1.8).expect("pose"),
    ];
    let start = Vector3::new(0.0, 0.0, 0.0);
    let (mut lib_ok, mut cli_ok) = (0, 0);
    tpgp_bin();
    let clock = std::time::Instant::now();
    for i in 0..n {
        let damaged = corrupt(&bytes, kind, i);
        let what = format!("{kind:?} case {i} of {MODEL_FILE}");
        std::fs::write(&path, &damaged).expect("write case");
        let result = catch_unwind(AssertUnwindSafe(|| {
            Model::load(&path).map(|m| rollout(&m, &start, &frames, &RolloutOptions::default()))
        }));
        match result {
            Err(_) => panic!("{what}: loading or rolling out panicked"),
            Ok(Err(e)) => assert!(e.to_string().contains("corrupt.json"), "{what}: {e}"),
            Ok(Ok(Err(e))) => assert!(!e.to_string().is_empty(), "{what}"),
            Ok(Ok(Ok(traj))) => {
                lib_ok += 1;
                assert!(
                    traj.positions.iter().all(|p| p.iter().all(|v| v.is_finite())),
                    "{what}: a loaded model rolled out to non-finite positions"
                );
            }
        }

        let _ = std::fs::remove_file(&out_csv);
        let args = [
            "rollout",
            s(&path),
            "--frame",
            "frame1=5.1,4.76,-0.25",
            "--frame",
            "frame2=1.8,8.23,1.8",
            "--start",
            "0,0",
            "-o",
            s(&out_csv),
        ];
        let out = tpgp(dir.path(), &args);
        if check_exit(&format!("rollout, {what}"), &out) == 0 {
            cli_ok += 1;
            let csv = std::fs::read_to_string(&out_csv).expect("rollout wrote its output");
            for line in csv.lines().skip(1) {
                assert!(
                    line.split(',').all(|v| v.parse::<f64>().is_ok_and(f64::is_finite)),
                    "rollout, {what}: bad row {line}"
                );
            }
        } else {
            assert!(!out_csv.exists(), "rollout, {what}: failed but left an output file");
        }
    }
    println!(
        "{kind:?}: {n} model cases in {:.1} s; library loaded and rolled out {lib_ok}, CLI {cli_ok}",
        clock.elapsed().as_secs_f64()
    );
}

#[test]
fn mcap_bit_flips() {
    mcap_battery(Kind::BitFlip);
}

#[test]
fn mcap_truncations() {
    mcap_battery(Kind::Truncate);
}

#[test]
fn model_bit_flips() {
    model_battery(Kind::BitFlip);
}

#[test]
fn model_truncations() {
    model_battery(Kind::Truncate);
}

#[test]
fn corruptions_are_deterministic_and_real() {
    let bytes = read(mcap_files()[0]);
    for i in 0..50 {
        let a = corrupt(&bytes, Kind::BitFlip, i);
        assert_eq!(a, corrupt(&bytes, Kind::BitFlip, i));
        assert_eq!(a.len(), bytes.len());
        let t = corrupt(&bytes, Kind::Truncate, i);
        assert!(t.len() < bytes.len());
        assert_eq!(t[..], bytes[..t.len()]);
    }
    // Flips of the same bit twice could cancel, but never in all of these cases.
    assert!((0..50).filter(|i| corrupt(&bytes, Kind::BitFlip, *i) != bytes).count() > 45);
}

/// Inputs the fuzzers found (fuzz/regressions/TARGET/): each must now fail cleanly, without a
/// panic and without any allocation beyond a few MiB (the files are a few KiB).
#[test]
fn fuzz_findings_stay_fixed() {
    const MAX_REQUEST: usize = 16 << 20;
    let dir = root().join("fuzz/regressions");
    let mut checked = 0;
    for target in std::fs::read_dir(&dir).expect("fuzz/regressions") {
        let target = target.expect("entry").path();
        let name = target.file_name().and_then(|n| n.to_str()).unwrap_or("").to_string();
        for case in std::fs::read_dir(&target).expect("target dir") {
            let case = case.expect("entry").path();
            let bytes = std::fs::read(&case).expect("read case");
            let what = case.display().to_string();
            let (result, largest) = largest_request(|| {
                catch_unwind(AssertUnwindSafe(|| match name.as_str() {
                    "mcap_read" => {
                        check_mcap_library(&what, &bytes);
                    }
                    "model" => {
                        let text = String::from_utf8_lossy(&bytes);
                        let _ = Model::from_json(&text, Path::new("fuzz.json"));
                    }
                    other => panic!("no regression runner for fuzz target {other}"),
                }))
            });
            assert!(result.is_ok(), "{what}: panicked");
            assert!(largest <= MAX_REQUEST, "{what}: asked for {largest} bytes at once");
            checked += 1;
        }
    }
    assert!(checked > 0, "no regression inputs under {}", dir.display());
}

/// The caps reach the binary as flags, and going over one names the flag that raises it.
#[test]
fn limits_through_the_cli() {
    let dir = tempfile::tempdir().expect("tempdir");
    let demo = root().join(mcap_files()[0]);
    let out = tpgp(dir.path(), &["inspect", s(&demo), "--max-samples", "10"]);
    assert_eq!(check_exit("inspect --max-samples 10", &out), 1);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("over the limit of 10 samples") && stdout.contains("--max-samples"));
    let out = tpgp(dir.path(), &["inspect", s(&demo), "--max-record-bytes", "100"]);
    assert_eq!(check_exit("inspect --max-record-bytes 100", &out), 1);
    assert!(String::from_utf8_lossy(&out.stderr).contains("--max-record-bytes"));

    let config = dir.path().join("big.json");
    std::fs::write(&config, r#"{"gp": {"inducing": 5000}}"#).expect("write config");
    let model = dir.path().join("m.json");
    let train = |extra: &[&str]| {
        let mut args = vec!["-q", "train", s(&demo), s(&demo), "--config", s(&config)];
        args.extend_from_slice(&["-o", s(&model)]);
        args.extend_from_slice(extra);
        tpgp(dir.path(), &args)
    };
    let out = train(&[]);
    assert_eq!(check_exit("train with 5000 inducing points", &out), 2);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("5000 inducing points (gp.inducing)"), "{stderr}");
    assert!(stderr.contains("over the limit of 2000") && stderr.contains("--max-inducing"));
    assert!(!model.exists());
    // Raised, the same configuration gets past the check (and is then capped by the data).
    let out = train(&["--max-inducing", "5000"]);
    assert!(!String::from_utf8_lossy(&out.stderr).contains("--max-inducing"));
}
