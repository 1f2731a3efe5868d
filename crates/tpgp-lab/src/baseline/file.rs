//! The TP-GMM model file, and one loader for both kinds of model file.
//!
//! A TP-GMM file is JSON in the same envelope as a TPGP one ([`tpgp_core::file`]), with its own
//! format name: `{"format": "tpgp-tpgmm", "version": 1, "model": {...}}`. It carries the frame
//! names (so poses can be given by name), the reproduction method and the fitted [`TpGmm`]. The
//! same guarantees hold: every f64 round-trips, the version is checked before the contents, the
//! contents are validated on load (so a reproduction can never index out of bounds) and the
//! file is written atomically and safely ([`tpgp_core::file::write_atomic`]).
//!
//! [`AnyModel::load`] reads the header once and hands the file to the loader of its format,
//! so every command can take either file.

use std::path::Path;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use tpgp_core::file::{self, FileError, Format};

use super::{BaselineError, Reproduction, TpGmm, TpGmmConfig};
use tpgp_core::demo::Demonstration;
use tpgp_core::geometry::Pose;
use tpgp_core::model::{self, Model};

/// The TP-GMM model file format.
pub const FORMAT: Format =
    Format { name: "tpgp-tpgmm", version: 1, oldest: 1, upgrade: None, describe: "TP-GMM model" };
/// Name written in every TP-GMM model file.
pub const FORMAT_NAME: &str = FORMAT.name;
/// Version of the TP-GMM file format this build writes and reads.
pub const FORMAT_VERSION: u32 = FORMAT.version;
/// Largest [`TpGmm::steps`] a file may hold: a reproduction keeps a `2 dim x 2 dim` matrix per
/// step, so a hostile step count must not exhaust memory (training writes a few hundred).
pub const MAX_STEPS: usize = 100_000;

/// A TP-GMM with what a command needs around it: the names of its task frames and how it
/// reproduces a trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TpGmmModel {
    /// Names of the task frames, in the order poses are given.
    pub frame_names: Vec<String>,
    /// How [`TpGmmModel::reproduce`] produces the trajectory.
    pub reproduction: Reproduction,
    /// The fitted mixture.
    pub gmm: TpGmm,
}

impl TpGmmModel {
    /// Fit a TP-GMM to demonstrations whose frames are named `frame_names` (in their order).
    pub fn fit(
        demos: &[Demonstration],
        frame_names: &[String],
        config: &TpGmmConfig,
        reproduction: Reproduction,
    ) -> Result<TpGmmModel, BaselineError> {
        let gmm = TpGmm::fit(demos, config)?;
        let model = TpGmmModel { frame_names: frame_names.to_vec(), reproduction, gmm };
        model.validate()?;
        Ok(model)
    }

    /// Spatial dimension (2 or 3).
    pub fn dim(&self) -> usize {
        self.gmm.dim()
    }

    /// Number of task frames.
    pub fn frames(&self) -> usize {
        self.frame_names.len()
    }

    /// Check the frame names against the mixture and the mixture itself.
    pub fn validate(&self) -> Result<(), BaselineError> {
        let bad = |m: String| Err(BaselineError::InvalidModel(m));
        if self.frame_names.len() != self.gmm.frames() {
            return bad(format!(
                "{} frame names for a mixture of {} task frames",
                self.frame_names.len(),
                self.gmm.frames()
            ));
        }
        for (i, n) in self.frame_names.iter().enumerate() {
            if n.is_empty() {
                return bad(format!("frame name {i} is empty"));
            }
            if self.frame_names[..i].contains(n) {
                return bad(format!("frame name '{n}' appears twice"));
            }
        }
        if self.gmm.steps() > MAX_STEPS {
            return bad(format!("steps is {}, at most {MAX_STEPS} is accepted", self.gmm.steps()));
        }
        self.gmm.validate()
    }

    /// The planned trajectory from `start` (at rest) for the task frames `frames` (in
    /// [`TpGmmModel::frame_names`] order), over the model's number of steps: row 0 is the
    /// start for [`Reproduction::Lqr`], the GMR mean at progress 0 for [`Reproduction::Gmr`].
    pub fn reproduce(
        &self,
        start: &Vector3<f64>,
        frames: &[Pose],
    ) -> Result<Vec<Vector3<f64>>, BaselineError> {
        self.gmm.reproduce(start, frames, self.reproduction)
    }

    /// Progress of each row of a reproduction: `i / (steps - 1)`.
    pub fn progress(&self) -> Vec<f64> {
        let n = self.gmm.steps();
        (0..n).map(|i| i as f64 / (n.max(2) - 1) as f64).collect()
    }

    /// The model file contents as a JSON string.
    pub fn to_json(&self) -> String {
        FORMAT.to_json(self)
    }

    /// Parse and validate TP-GMM model file contents; `path` only names the source in errors.
    pub fn from_json(text: &str, path: &Path) -> Result<TpGmmModel, FileError> {
        let model: TpGmmModel = FORMAT.from_json(text, path)?;
        model.validate().map_err(|e| {
            let message = match e {
                BaselineError::InvalidModel(m) => m,
                other => other.to_string(),
            };
            FORMAT.invalid(path, message)
        })?;
        Ok(model)
    }

    /// Write the model atomically and safely ([`file::write_atomic`]); `inputs` are the files
    /// it was made from, which the output must not replace.
    pub fn save(&self, path: &Path, inputs: &[&Path]) -> Result<(), FileError> {
        file::write_atomic(path, self.to_json().as_bytes(), inputs)
    }

    /// Read and validate a TP-GMM model file.
    pub fn load(path: &Path) -> Result<TpGmmModel, FileError> {
        Self::from_json(&file::read_to_string(path)?, path)
    }
}

/// Either kind of model file.
// One value per loaded file, so the variants' size difference costs nothing worth a Box.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum AnyModel {
    /// A TPGP model (`tpgp-model`).
    Tpgp(Model),
    /// A TP-GMM model (`tpgp-tpgmm`).
    TpGmm(TpGmmModel),
}

impl AnyModel {
    /// Read a model file of either format, telling them apart by the `format` field.
    pub fn load(path: &Path) -> Result<AnyModel, FileError> {
        Self::from_json(&file::read_to_string(path)?, path)
    }

    /// Parse model file contents of either format; `path` only names the source in errors.
    /// Text that is not JSON or has no format name goes to the TPGP loader, so its errors
    /// read as they always have.
    pub fn from_json(text: &str, path: &Path) -> Result<AnyModel, FileError> {
        match file::format_name(text).as_deref() {
            Some(FORMAT_NAME) => Ok(AnyModel::TpGmm(TpGmmModel::from_json(text, path)?)),
            Some(other) if other != model::FORMAT_NAME => Err(FileError::WrongFormat {
                path: path.to_path_buf(),
                found: other.to_string(),
                expected: format!("'{}' or '{FORMAT_NAME}'", model::FORMAT_NAME),
            }),
            _ => Ok(AnyModel::Tpgp(Model::from_json(text, path)?)),
        }
    }

    /// `"tpgp"` or `"tpgmm"`, as `--method` names them.
    pub fn method(&self) -> &'static str {
        match self {
            AnyModel::Tpgp(_) => "tpgp",
            AnyModel::TpGmm(_) => "tpgmm",
        }
    }

    /// Spatial dimension (2 or 3).
    pub fn dim(&self) -> usize {
        match self {
            AnyModel::Tpgp(m) => m.dim,
            AnyModel::TpGmm(m) => m.dim(),
        }
    }

    /// Names of the task frames.
    pub fn frame_names(&self) -> &[String] {
        match self {
            AnyModel::Tpgp(m) => &m.frame_names,
            AnyModel::TpGmm(m) => &m.frame_names,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{Task, generate};

    fn model() -> TpGmmModel {
        let set = generate(Task::TwoFrame, 4, 2, 3).expect("synth");
        let config = TpGmmConfig { components: 4, ..TpGmmConfig::default() };
        TpGmmModel::fit(&set.train, &set.frame_names, &config, Reproduction::Lqr).expect("fit")
    }

    fn tmp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("tpgp-tpgmm-file-{}-{name}", std::process::id()))
    }

    #[test]
    fn round_trips_exactly_and_reproduces_the_same() {
        let m = model();
        let path = tmp("round.json");
        m.save(&path, &[]).expect("save");
        let back = TpGmmModel::load(&path).expect("load");
        assert_eq!(back, m);
        let any = AnyModel::load(&path).expect("any");
        assert_eq!(any.method(), "tpgmm");
        assert_eq!(any.frame_names(), m.frame_names.as_slice());
        let set = generate(Task::TwoFrame, 4, 2, 3).expect("synth");
        let d = &set.test[0];
        let a = m.reproduce(&d.positions()[0], d.frames()).expect("a");
        let b = back.reproduce(&d.positions()[0], d.frames()).expect("b");
        assert_eq!(a, b);
        assert_eq!(a.len(), m.progress().len());
        assert_eq!(m.progress()[0], 0.0);
        assert_eq!(*m.progress().last().expect("rows"), 1.0);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn tells_formats_apart_and_names_the_file() {
        let m = model();
        let p = Path::new("some/model.json");
        let text = m.to_json();
        assert!(matches!(AnyModel::from_json(&text, p), Ok(AnyModel::TpGmm(_))));
        // A TP-GMM file given to the TPGP loader is refused by format name, and vice versa.
        let e = Model::from_json(&text, p).expect_err("wrong loader").to_string();
        assert!(e.contains("some/model.json") && e.contains("tpgp-tpgmm"), "{e}");
        let e = TpGmmModel::from_json(r#"{"format":"tpgp-model","version":1}"#, p)
            .expect_err("wrong loader")
            .to_string();
        assert!(e.contains("expected 'tpgp-tpgmm'"), "{e}");
        for (text, needle) in [
            ("not json", "not a valid tpgp model file"),
            (r#"{"format":"other"}"#, "format is 'other', expected 'tpgp-model' or 'tpgp-tpgmm'"),
            (r#"{"version":1}"#, "no format field"),
        ] {
            let e = AnyModel::from_json(text, p).expect_err(text).to_string();
            assert!(e.contains("some/model.json") && e.contains(needle), "{text}: {e}");
        }
    }

    #[test]
    fn rejects_other_versions_and_inconsistent_contents() {
        let m = model();
        let p = Path::new("m.json");
        let mut v: serde_json::Value = serde_json::from_str(&m.to_json()).expect("json");
        v["version"] = 7.into();
        let e = AnyModel::from_json(&v.to_string(), p).expect_err("version").to_string();
        assert!(e.contains("format version 7, this tpgp reads version 1"), "{e}");

        let mut v: serde_json::Value = serde_json::from_str(&m.to_json()).expect("json");
        v["model"]["frame_names"] = serde_json::json!(["only_one"]);
        let e = AnyModel::from_json(&v.to_string(), p).expect_err("names").to_string();
        assert!(e.contains("invalid TP-GMM model: 1 frame names for a mixture of 2"), "{e}");

        let mut v: serde_json::Value = serde_json::from_str(&m.to_json()).expect("json");
        v["model"]["frame_names"] = serde_json::json!(["a", "a"]);
        let e = AnyModel::from_json(&v.to_string(), p).expect_err("dup").to_string();
        assert!(e.contains("'a' appears twice"), "{e}");

        let mut v: serde_json::Value = serde_json::from_str(&m.to_json()).expect("json");
        v["model"]["gmm"]["priors"][0] = serde_json::json!(-1.0);
        let e = AnyModel::from_json(&v.to_string(), p).expect_err("priors").to_string();
        assert!(e.contains("priors must be finite"), "{e}");

        let mut v: serde_json::Value = serde_json::from_str(&m.to_json()).expect("json");
        v["model"]["gmm"]["steps"] = serde_json::json!(MAX_STEPS + 1);
        let e = AnyModel::from_json(&v.to_string(), p).expect_err("steps").to_string();
        assert!(e.contains("at most"), "{e}");

        let text = m.to_json();
        let e = AnyModel::from_json(&text[..text.len() / 2], p).expect_err("cut").to_string();
        assert!(e.contains("m.json"), "{e}");
    }
}
