//! End-to-end tests of `tpgp plot`: each kind drawn to PNG and SVG from a model trained on
//! the shipped two-frame data; the PNG must decode, have the requested size and show the
//! frame colours where something coloured is drawn (and not where nothing is); the SVG must
//! hold the drawn lines. Bad input exits non-zero, names the file and leaves no output.

mod support;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use support::{entries, fails, ok, root};

/// Colours of frames 1 and 2 (the paper's blue and pink), as `tpgp plot` draws them.
const BLUE: [u8; 3] = [31, 119, 180];
const PINK: [u8; 3] = [227, 119, 194];

fn data(rel: &str) -> String {
    root().join("data").join(rel).display().to_string()
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// One model trained on data/two_frame/train, shared by the tests (training is the slow part).
fn model() -> &'static Path {
    static MODEL: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, path) = MODEL.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("two_frame.model.json");
        ok(dir.path(), &["-q", "train", &data("two_frame/train"), "-o", s(&path), "--no-select"]);
        (dir, path)
    });
    path
}

/// A decoded PNG: size and RGB pixels.
struct Picture {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

impl Picture {
    fn read(path: &Path) -> Picture {
        let bytes = std::fs::read(path).expect("read png");
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}: no PNG signature", path.display());
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().expect("PNG");
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).expect("PNG frame");
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        buf.truncate(info.buffer_size());
        Picture { width: info.width, height: info.height, rgb: buf }
    }

    fn count(&self, f: impl Fn([u8; 3]) -> bool) -> usize {
        self.rgb.chunks_exact(3).filter(|p| f([p[0], p[1], p[2]])).count()
    }

    fn non_white(&self) -> usize {
        self.count(|p| p != [255, 255, 255])
    }

    fn exactly(&self, c: [u8; 3]) -> usize {
        self.count(|p| p == c)
    }

    /// Pixels strictly between blue and pink: where a rollout blends the two frames.
    fn blends(&self) -> usize {
        self.count(|p| {
            let between = |k: usize| p[k] > BLUE[k].min(PINK[k]) && p[k] < BLUE[k].max(PINK[k]);
            between(0) && between(2) && p[1] == 119
        })
    }
}

#[test]
fn paths_png_and_svg_show_coloured_rollouts() {
    let model = model();
    let dir = tempfile::tempdir().unwrap();
    let rollout_on = [data("two_frame/test/demo_000.mcap"), data("two_frame/test/demo_001.mcap")];
    let png = dir.path().join("paths.png");
    let train = data("two_frame/train");
    let mut args = vec!["plot", s(model), "--demos", &train];
    args.extend(["--rollout-on", &rollout_on[0], &rollout_on[1], "-o", s(&png)]);
    let out = ok(dir.path(), &args);
    assert!(out.contains("paths.png"), "{out}");
    let pic = Picture::read(&png);
    assert_eq!((pic.width, pic.height), (900, 900));
    let total = (pic.width * pic.height) as usize;
    assert!(pic.non_white() > total / 50, "only {} non-white pixels", pic.non_white());
    // Rollout lines are 3 px wide and hundreds of pixels long in each pure frame colour.
    let (blue, pink) = (pic.exactly(BLUE), pic.exactly(PINK));
    assert!(blue > 800 && pink > 800, "blue {blue}, pink {pink} pixels");
    assert!(pic.blends() > 20, "no blended (frame1 -> frame2) segment: {}", pic.blends());

    // Without rollouts the pure colours only remain in the legend: the pixels above are the
    // rollouts'.
    let demos_only = dir.path().join("demos.png");
    ok(dir.path(), &["plot", s(model), "--demos", &train, "-o", s(&demos_only)]);
    let bare = Picture::read(&demos_only);
    assert!(bare.non_white() > total / 100, "demonstrations missing");
    let (blue, pink) = (bare.exactly(BLUE), bare.exactly(PINK));
    assert!(blue < 300 && pink < 300, "without rollouts: blue {blue}, pink {pink} pixels");

    let svg = dir.path().join("paths.svg");
    let mut args = vec!["plot", s(model)];
    args.extend(["--rollout-on", &rollout_on[0], "-o", s(&svg), "--size", "640x480"]);
    ok(dir.path(), &args);
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.trim_end().ends_with("</svg>"), "not an SVG");
    assert!(text.contains(r#"width="640" height="480""#));
    // One polyline per rollout step (over a hundred steps), in the frame colours.
    let polylines = text.matches("<polyline").count();
    assert!(polylines > 100, "{polylines} polylines");
    assert!(text.contains("#1F77B4") && text.contains("#E377C2"), "frame colours missing");
    assert!(text.contains("frame1") && text.contains("frame2"), "legend missing");
    assert_eq!(entries(dir.path()), ["demos.png", "paths.png", "paths.svg"]);
}

#[test]
fn relevance_png_and_svg() {
    let model = model();
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("relevance.png");
    ok(dir.path(), &["plot", s(model), "--kind", "relevance", "-o", s(&png)]);
    let pic = Picture::read(&png);
    assert_eq!((pic.width, pic.height), (900, 500));
    // Two 3 px curves across the whole plot width, each a frame colour.
    let (blue, pink) = (pic.exactly(BLUE), pic.exactly(PINK));
    assert!(blue > 1500 && pink > 1500, "blue {blue}, pink {pink} pixels");

    let svg = dir.path().join("relevance.SVG");
    ok(dir.path(), &["plot", s(model), "--kind", "relevance", "-o", s(&svg)]);
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg"));
    let curves = text
        .matches("<polyline")
        .zip(text.split("<polyline").skip(1))
        .filter(|(_, rest)| rest.contains("#1F77B4") || rest.contains("#E377C2"))
        .count();
    assert!(curves >= 2, "{curves} coloured polylines");
}

#[test]
fn alignment_png_and_svg_mark_points_per_frame() {
    let model = model();
    let dir = tempfile::tempdir().unwrap();
    let train = data("two_frame/train");
    let png = dir.path().join("alignment.png");
    let out = ok(
        dir.path(),
        &["plot", s(model), "--kind", "alignment", "--demos", &train, "-o", s(&png)],
    );
    assert!(out.contains("10 demonstrations"), "{out}");
    let pic = Picture::read(&png);
    // Ten filled markers of radius 5 per frame, plus the legend's.
    let (blue, pink) = (pic.exactly(BLUE), pic.exactly(PINK));
    assert!(blue > 500 && pink > 500, "blue {blue}, pink {pink} pixels");
    assert!(pic.non_white() > (pic.width * pic.height) as usize / 100);

    let svg = dir.path().join("alignment.svg");
    ok(dir.path(), &["plot", s(model), "--kind", "alignment", "--demos", &train, "-o", s(&svg)]);
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.matches("<polyline").count() >= 10, "demonstration lines missing");
    let filled = |c: &str| text.matches(&format!(r##"fill="{c}""##)).count();
    // One alignment point per demonstration and frame (the guard may drop a few) + legend.
    assert!(filled("#1F77B4") >= 9 && filled("#E377C2") >= 9, "alignment markers missing");
}

#[test]
fn bad_inputs_fail_cleanly_and_leave_no_file() {
    let model = model();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let train = data("two_frame/train");

    let e = fails(d, 2, &["plot", s(model), "--demos", &train, "-o", "paths.jpg"]);
    assert!(e.contains("paths.jpg") && e.contains(".png"), "{e}");
    let e = fails(d, 2, &["plot", s(model), "--demos", &train, "-o", "paths"]);
    assert!(e.contains("paths"), "{e}");

    let e = fails(d, 1, &["plot", "missing.model.json", "--kind", "relevance", "-o", "r.png"]);
    assert!(e.contains("missing.model.json"), "{e}");
    std::fs::write(d.join("broken.json"), "{\"dim\": 2").unwrap();
    let e = fails(d, 1, &["plot", "broken.json", "--kind", "relevance", "-o", "r.svg"]);
    assert!(e.contains("broken.json"), "{e}");
    std::fs::remove_file(d.join("broken.json")).unwrap();

    let e = fails(d, 1, &["plot", s(model), "--kind", "relevance", "-o", "no/such/dir/r.png"]);
    assert!(e.contains("no/such/dir"), "{e}");
    let e = fails(d, 2, &["plot", s(model), "--kind", "relevance", "-o", "."]);
    assert!(e.contains("directory"), "{e}");

    let e = fails(d, 1, &["plot", s(model), "--demos", "nothing_here", "-o", "p.png"]);
    assert!(e.contains("nothing_here"), "{e}");
    // Each kind refuses inputs it would ignore, and asks for those it needs.
    let e = fails(d, 2, &["plot", s(model), "-o", "p.png"]);
    assert!(e.contains("--demos") && e.contains("--rollout-on"), "{e}");
    let e =
        fails(d, 2, &["plot", s(model), "--kind", "relevance", "--demos", &train, "-o", "p.png"]);
    assert!(e.contains("--kind relevance"), "{e}");
    let e = fails(d, 2, &["plot", s(model), "--kind", "alignment", "-o", "p.png"]);
    assert!(e.contains("--demos"), "{e}");
    let e = fails(d, 2, &["plot", s(model), "--kind", "relevance", "--size", "5x5", "-o", "p.png"]);
    assert!(e.contains("5x5"), "{e}");
    assert!(entries(d).is_empty(), "left behind: {:?}", entries(d));

    // A failed run leaves an existing picture as it was.
    std::fs::write(d.join("keep.png"), b"old").unwrap();
    fails(d, 1, &["plot", "missing.model.json", "--kind", "relevance", "-o", "keep.png"]);
    assert_eq!(std::fs::read(d.join("keep.png")).unwrap(), b"old");
    assert_eq!(entries(d), ["keep.png"]);
}
