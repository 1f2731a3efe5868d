//! The file layer's writes (`tpgp_core::file`): never onto an input or a non-regular file,
//! links written through, permissions kept, no temporary file left behind (issue 20).
#![cfg(unix)]

use std::os::unix::fs::{FileTypeExt, PermissionsExt};
use std::path::{Path, PathBuf};

use tpgp_core::file::{FileError, check_output, write_atomic, write_with};

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn devices_fifos_and_directories_are_refused_and_left_alone() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("pipe");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    for (path, kind) in [
        (PathBuf::from("/dev/null"), "a device"),
        // A link to the terminal or pipe the test runs on; either way not a regular file.
        (PathBuf::from("/dev/stdout"), ""),
        (fifo.clone(), "a FIFO"),
        (dir.path().to_path_buf(), "a directory"),
    ] {
        let err = write_atomic(&path, b"x", &[]).unwrap_err();
        assert!(matches!(err, FileError::NotRegular { .. }), "{}: {err}", path.display());
        assert!(err.to_string().contains(kind), "{err}");
        assert!(err.to_string().contains("not a regular file"), "{err}");
    }
    assert!(std::fs::symlink_metadata("/dev/null").unwrap().file_type().is_char_device());
    assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
    assert_eq!(names(dir.path()), ["pipe"], "nothing written beside them");
}

#[test]
fn an_output_that_is_an_input_is_refused_by_device_and_inode() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("a.mcap");
    std::fs::write(&input, b"recording").unwrap();
    let hard = dir.path().join("hard.mcap");
    std::fs::hard_link(&input, &hard).unwrap();
    let soft = dir.path().join("soft.mcap");
    std::os::unix::fs::symlink(&input, &soft).unwrap();
    let bag = dir.path().join("bag");
    std::fs::create_dir(&bag).unwrap();
    let inside = bag.join("bag_0.mcap");
    std::fs::write(&inside, b"bag recording").unwrap();
    for (out, inputs) in [
        (&input, vec![input.as_path()]),
        (&hard, vec![input.as_path()]),
        (&soft, vec![input.as_path()]),
        (&input, vec![soft.as_path()]),
        // An input directory (a rosbag2 bag, a folder of recordings) holds inputs too.
        (&inside, vec![bag.as_path()]),
        (&inside, vec![dir.path()]),
    ] {
        let err = write_atomic(out, b"model", &inputs).unwrap_err();
        assert!(matches!(err, FileError::SameAsInput { .. }), "{}: {err}", out.display());
        assert!(err.to_string().contains("is also an input"), "{err}");
        assert!(check_output(out, &inputs).is_err());
    }
    assert_eq!(std::fs::read(&input).unwrap(), b"recording");
    assert_eq!(std::fs::read(&inside).unwrap(), b"bag recording");
    // Another file in the same directory is fine.
    let model = dir.path().join("model.json");
    write_atomic(&model, b"model", &[input.as_path(), bag.as_path()]).unwrap();
    assert_eq!(std::fs::read(&model).unwrap(), b"model");
}

#[test]
fn a_symbolic_link_is_written_through_and_stays_a_link() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("real.json");
    std::fs::write(&target, b"old").unwrap();
    let link = dir.path().join("link.json");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    write_atomic(&link, b"new", &[]).unwrap();
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    assert_eq!(std::fs::read(&target).unwrap(), b"new");
    // A link to nothing is refused, and nothing is created.
    let dangling = dir.path().join("dangling.json");
    std::os::unix::fs::symlink(dir.path().join("missing.json"), &dangling).unwrap();
    let err = write_atomic(&dangling, b"x", &[]).unwrap_err();
    assert!(matches!(err, FileError::DanglingLink { .. }), "{err}");
    assert_eq!(names(dir.path()), ["dangling.json", "link.json", "real.json"]);
}

#[test]
fn a_replaced_file_keeps_its_permissions() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.json");
    std::fs::write(&path, b"old").unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    write_atomic(&path, b"new", &[]).unwrap();
    assert_eq!(std::fs::metadata(&path).unwrap().permissions().mode() & 0o777, 0o600);
    assert_eq!(std::fs::read(&path).unwrap(), b"new");
}

#[test]
fn a_failed_write_leaves_the_old_file_and_no_temporary_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.json");
    std::fs::write(&path, b"old").unwrap();
    let result: Result<(), FileError> = write_with(&path, &[], |f| {
        use std::io::Write;
        f.write_all(b"half").unwrap();
        Err(FileError::Io {
            path: path.clone(),
            action: "cannot write",
            source: std::io::ErrorKind::WriteZero.into(),
        })
    });
    assert!(result.is_err());
    assert_eq!(std::fs::read(&path).unwrap(), b"old");
    assert_eq!(names(dir.path()), ["m.json"]);
}

#[test]
fn temporary_files_of_dead_runs_are_removed_by_the_next_write() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.json");
    // No process has a PID this large (Linux caps them at 2^22).
    let dead = dir.path().join(".m.json.tmp-999999999-0");
    // PID 1 is always alive; this process is alive; another target's file is not ours.
    let alive = dir.path().join(".m.json.tmp-1-0");
    let own = dir.path().join(format!(".m.json.tmp-{}-77", std::process::id()));
    let other = dir.path().join(".n.json.tmp-999999999-0");
    for p in [&dead, &alive, &own, &other] {
        std::fs::write(p, b"partial").unwrap();
    }
    write_atomic(&path, b"model", &[]).unwrap();
    let left = names(dir.path());
    assert!(!left.contains(&".m.json.tmp-999999999-0".to_string()), "{left:?}");
    for p in [&alive, &own, &other] {
        assert!(p.exists(), "{} removed", p.display());
    }
}
