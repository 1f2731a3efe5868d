//! `tpgp bench active`: both strategies on every source (a synthetic task, the second
//! generator, human shapes from `--lasa`), each curve starting from the same two
//! demonstrations, the document and figure written; a `--lasa` folder without shapes is an
//! error naming the flag.

mod support;

use std::f64::consts::PI;

use support::{fails, ok};

/// A `human.json` as scripts/lasa.py writes it: 7 quarter circles ending at their origin.
fn write_shape(dir: &std::path::Path) {
    let n = 41;
    let positions: Vec<Vec<[f64; 2]>> = (0..7)
        .map(|k| {
            let r = 30.0 + 2.0 * k as f64;
            (0..n)
                .map(|i| {
                    let t = i as f64 / (n - 1) as f64 * PI / 2.0;
                    [r * t.cos(), r * t.sin() - r]
                })
                .collect()
        })
        .collect();
    let times: Vec<Vec<f64>> = vec![(0..n).map(|i| i as f64 * 0.05).collect(); 7];
    let json = serde_json::json!({ "shape": "arc", "times": times, "positions": positions });
    std::fs::create_dir_all(dir.join("arc")).unwrap();
    std::fs::write(dir.join("arc/human.json"), json.to_string()).unwrap();
}

/// The table rows of one section: `(strategy, success values, Frechet values)`.
fn rows<'a>(md: &'a str, section: &str) -> Vec<(&'a str, &'a str, &'a str)> {
    let body = md.split(&format!("## {section}\n")).nth(1).unwrap_or_else(|| panic!("{section}"));
    body.lines()
        .take_while(|l| !l.starts_with("## "))
        .filter(|l| l.starts_with("| suggested") || l.starts_with("| random"))
        .map(|l| {
            let c: Vec<&str> = l.split('|').map(str::trim).collect();
            (c[1], c[3], c[4])
        })
        .collect()
}

#[test]
fn both_strategies_on_every_source_from_the_same_start() {
    let dir = tempfile::tempdir().unwrap();
    let lasa = dir.path().join("lasa");
    write_shape(&lasa);
    let out = dir.path().join("docs");
    let args = [
        "bench",
        "active",
        "--tasks",
        "two_frame",
        "--scenes",
        "approach_reach",
        "--max",
        "3",
        "--test",
        "2",
        "--pool",
        "4",
        "--seeds",
        "30",
        "--lasa",
    ];
    let mut args: Vec<&str> = args.to_vec();
    args.extend([lasa.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    ok(dir.path(), &args);
    let md = std::fs::read_to_string(out.join("active.md")).unwrap();
    for section in ["two_frame", "approach_reach", "lasa arc"] {
        let r = rows(&md, section);
        assert_eq!(r.iter().map(|r| r.0).collect::<Vec<_>>(), ["suggested", "random"], "{md}");
        for (_, success, frechet) in &r {
            assert_eq!(success.split(' ').count(), 2, "one value per count 2..=3: {success}");
            assert_eq!(frechet.split(' ').count(), 2, "{frechet}");
        }
        // Both curves start from the same two demonstrations, so their first points agree.
        let first = |s: &str| s.split(' ').next().unwrap().to_string();
        assert_eq!(first(r[0].1), first(r[1].1), "{section}");
        assert_eq!(first(r[0].2), first(r[1].2), "{section}");
    }
    let png = std::fs::read(out.join("active.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"));

    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let err = fails(
        dir.path(),
        1,
        &["bench", "active", "--tasks", "two_frame", "--lasa", empty.to_str().unwrap()],
    );
    assert!(err.contains("--lasa") && err.contains("human.json"), "{err}");
}
