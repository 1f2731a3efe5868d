//! `tpgp suggest`: the table, the JSON, the pasted `--frame` line that `tpgp rollout` takes,
//! `--box` and `--around`, and errors that name the argument.

mod support;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use serde_json::Value;
use support::{fails, ok, root};

fn data(rel: &str) -> String {
    root().join("data").join(rel).display().to_string()
}

/// A small model on data/two_frame/train, trained once for the file.
fn model() -> &'static Path {
    static CELL: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, path) = CELL.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let config = dir.path().join("small.json");
        std::fs::write(&config, r#"{"phi_grid": 40, "gp": {"inducing": 30, "max_iter": 20}}"#)
            .unwrap();
        let path = dir.path().join("m.json");
        let (c, p) = (config.to_str().unwrap(), path.to_str().unwrap());
        ok(
            dir.path(),
            &["-q", "train", &data("two_frame/train"), "--no-select", "--config", c, "-o", p],
        );
        (dir, path)
    });
    path
}

fn m() -> &'static str {
    model().to_str().unwrap()
}

fn suggest_json(extra: &[&str]) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let mut args = vec!["suggest", m(), "--candidates", "40", "--json"];
    args.extend_from_slice(extra);
    serde_json::from_str(&ok(dir.path(), &args)).unwrap()
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

#[test]
fn the_table_gives_lines_rollout_accepts() {
    let dir = tempfile::tempdir().unwrap();
    let text = ok(dir.path(), &["suggest", m(), "-n", "3", "--candidates", "40"]);
    assert!(text.contains("40 candidates from the demonstrated range"), "{text}");
    assert!(text.contains("frame1 (x,y,yaw)") && text.contains("frame2 (x,y,yaw)"), "{text}");
    let pasted: Vec<&str> =
        text.lines().map(str::trim).filter(|l| l.starts_with("--frame")).collect();
    assert_eq!(pasted.len(), 3, "{text}");
    for (rank, line) in (1..=3).zip(&pasted) {
        assert!(text.lines().any(|l| l.trim_start().starts_with(&format!("{rank} "))), "{text}");
        assert!(line.contains("--frame frame1=") && line.contains("--frame frame2="), "{line}");
        assert!(line.contains("--start "), "{line}");
    }
    // The first line pasted as it is into `tpgp rollout`.
    let mut args = vec!["rollout", m(), "-o", "out.csv"];
    args.extend(pasted[0].split_whitespace());
    ok(dir.path(), &args);
    let csv = std::fs::read_to_string(dir.path().join("out.csv")).unwrap();
    assert!(csv.lines().count() > 10, "{csv}");
}

#[test]
fn json_holds_ranked_suggestions_inside_the_region() {
    let doc = suggest_json(&["-n", "4"]);
    let s = doc["suggestions"].as_array().unwrap();
    assert_eq!(s.len(), 4, "{doc}");
    assert_eq!(doc["goals"].as_array().unwrap().len(), 2, "{doc}");
    let totals: Vec<f64> = s.iter().map(|x| num(&x["score"]["total"])).collect();
    assert!(totals.windows(2).all(|w| w[0] >= w[1]), "{totals:?}");
    for x in s {
        for name in ["frame1", "frame2"] {
            let pose = x["frames"][name].as_array().unwrap();
            let r = &doc["region"][name];
            for k in 0..2 {
                let v = num(&pose[k]);
                assert!(v >= num(&r["min"][k]) - 1e-9 && v <= num(&r["max"][k]) + 1e-9, "{x}");
            }
        }
        // The pasted arguments give the same poses, to the 6 decimals they print.
        let args = x["args"].as_str().unwrap();
        for name in ["frame1", "frame2"] {
            let prefix = format!("{name}=");
            let given = args.split_whitespace().find_map(|w| w.strip_prefix(&prefix)).unwrap();
            let values: Vec<f64> = given.split(',').map(|v| v.parse().unwrap()).collect();
            let pose = x["frames"][name].as_array().unwrap();
            assert_eq!(values.len(), pose.len(), "{args}");
            for (a, b) in values.iter().zip(pose) {
                assert!((a - num(b)).abs() <= 1e-6, "{args} vs {pose:?}");
            }
        }
    }
}

#[test]
fn a_box_bounds_the_suggestions() {
    let doc =
        suggest_json(&["-n", "3", "--box", "frame1=2,4,-1,1,0,0.5", "--box", "frame2=-6,-5,5,7"]);
    for x in doc["suggestions"].as_array().unwrap() {
        let f1 = x["frames"]["frame1"].as_array().unwrap();
        let (a, b, yaw) = (num(&f1[0]), num(&f1[1]), num(&f1[2]));
        assert!((2.0..=4.0).contains(&a) && (-1.0..=1.0).contains(&b), "{x}");
        assert!((-1e-9..=0.5 + 1e-9).contains(&yaw), "{x}");
        let f2 = x["frames"]["frame2"].as_array().unwrap();
        assert!((-6.0..=-5.0).contains(&num(&f2[0])) && (5.0..=7.0).contains(&num(&f2[1])), "{x}");
    }
}

#[test]
fn around_searches_near_a_recording() {
    let whole = suggest_json(&["-n", "1"]);
    let near = suggest_json(&["-n", "2", "--around", &data("two_frame/test/demo_000.mcap")]);
    for name in ["frame1", "frame2"] {
        for k in 0..2 {
            let width =
                |d: &Value| num(&d["region"][name]["max"][k]) - num(&d["region"][name]["min"][k]);
            assert!(width(&near) <= 0.5 * width(&whole) + 1e-9, "{name} {k}: {near}");
        }
    }
    assert_eq!(near["suggestions"].as_array().unwrap().len(), 2);
}

#[test]
fn bad_arguments_name_themselves() {
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec!["suggest", m()];
        args.extend_from_slice(extra);
        fails(dir.path(), 2, &args)
    };
    assert!(run(&["-n", "0"]).contains("--n is 0"));
    assert!(run(&["-n", "5", "--candidates", "3"]).contains("--candidates is 3"));
    assert!(run(&["--radius", "2"]).contains("--radius"));
    let e = run(&["--box", "nosuch=0,1,0,1"]);
    assert!(e.contains("--box nosuch") && e.contains("frame1, frame2"), "{e}");
    let e = run(&["--box", "frame1=0,1,0"]);
    assert!(e.contains("--box frame1") && e.contains("3 values"), "{e}");
    let e = run(&["--box", "frame1=1,0,0,1"]);
    assert!(e.contains("--box frame1") && e.contains("x range"), "{e}");
    let e = run(&["--box", "frame1=0,1,0,x"]);
    assert!(e.contains("--box frame1") && e.contains("'x'"), "{e}");
    let e = run(&["--start", "0,0,1"]);
    assert!(e.contains("--start"), "{e}");
}
