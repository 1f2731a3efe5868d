//! Outputs never destroy inputs or non-regular files (issue 20, items 2 and 3): `train`,
//! `rollout` and `plot` refuse an output that is one of their inputs or not a regular file, a
//! model output must be named `.json`, a symbolic link is written through, and a replaced
//! file keeps its permissions.
#![cfg(unix)]

use std::os::unix::fs::{FileTypeExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn tpgp(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tpgp")).current_dir(dir).args(args).output().unwrap()
}

/// Run and require exit `code`; returns stderr.
fn exits(dir: &Path, code: i32, args: &[&str]) -> String {
    let out = tpgp(dir, args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(code), "tpgp {args:?}: {stderr}");
    stderr
}

/// Three demonstrations of the shipped two-frame set, copied (the tests write beside them).
fn demos(dir: &Path) -> Vec<PathBuf> {
    (0..3)
        .map(|i| {
            let from = root().join(format!("data/two_frame/train/demo_00{i}.mcap"));
            let to = dir.join(format!("demo_{i}.mcap"));
            std::fs::copy(from, &to).unwrap();
            to
        })
        .collect()
}

/// A small configuration: the tests are about files, not about the skill.
fn config(dir: &Path) -> PathBuf {
    let path = dir.join("config.json");
    std::fs::write(&path, r#"{"phi_grid": 30, "gp": {"inducing": 15, "max_iter": 10}}"#).unwrap();
    path
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn train(dir: &Path, inputs: &[PathBuf], output: &Path) -> Output {
    let config = config(dir);
    let mut args = vec!["-q", "train", "--config", s(&config), "-o", s(output)];
    args.extend(inputs.iter().map(|p| s(p)));
    tpgp(dir, &args)
}

#[test]
fn train_refuses_an_input_a_fifo_and_a_name_that_is_not_json() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let inputs = demos(d);
    // A recording named like a model file, given as an input and as the output.
    let disguised = d.join("demo_3.json");
    std::fs::copy(&inputs[0], &disguised).unwrap();
    let before = std::fs::read(&disguised).unwrap();
    let all: Vec<PathBuf> = inputs.iter().cloned().chain([disguised.clone()]).collect();
    let out = train(d, &all, &disguised);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("is also an input"));
    assert_eq!(std::fs::read(&disguised).unwrap(), before, "the input is untouched");
    // The input folder holds the output.
    let out = train(d, &[d.to_path_buf()], &disguised);
    assert_eq!(out.status.code(), Some(2));

    let fifo = d.join("pipe.json");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let out = train(d, &inputs, &fifo);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("is a FIFO, not a regular file"));
    assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());

    let e = exits(d, 2, &["train", s(&inputs[0]), s(&inputs[1]), "-o", s(&inputs[2])]);
    assert!(e.contains("give a file name ending in .json"), "{e}");
    let e = exits(d, 2, &["train", s(&inputs[0]), s(&inputs[1]), "-o", "model.txt"]);
    assert!(e.contains("ending in .json"), "{e}");
}

#[test]
fn a_model_written_through_a_link_keeps_the_link_and_the_permissions() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let inputs = demos(d);
    let real = d.join("real.json");
    std::fs::write(&real, b"old").unwrap();
    std::fs::set_permissions(&real, std::fs::Permissions::from_mode(0o600)).unwrap();
    let link = d.join("link.json");
    std::os::unix::fs::symlink(&real, &link).unwrap();
    let out = train(d, &inputs, &link);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    let text = std::fs::read_to_string(&real).unwrap();
    assert!(text.starts_with(r#"{"format":"tpgp-model""#), "{}", &text[..40.min(text.len())]);
    assert_eq!(std::fs::metadata(&real).unwrap().permissions().mode() & 0o777, 0o600);

    // rollout and plot refuse their inputs (the model, the recording) as outputs.
    let rollout =
        |out: &Path| tpgp(d, &["rollout", s(&real), "--frames-from", s(&inputs[0]), "-o", s(out)]);
    for target in [&real, &link, &inputs[0]] {
        let before = std::fs::read(target).unwrap();
        let out = rollout(target);
        assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(String::from_utf8_lossy(&out.stderr).contains("is also an input"));
        assert_eq!(std::fs::read(target).unwrap(), before);
    }
    let out = rollout(&d.join("r.csv"));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let e = exits(d, 2, &["plot", s(&real), "--kind", "relevance", "-o", s(&real)]);
    assert!(e.contains("is also an input"), "{e}");
}
