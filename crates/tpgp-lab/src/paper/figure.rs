//! The figures of `tpgp bench paper`, described as data: which paths and relevance curves each
//! panel shows. Drawing them is the caller's (the CLI renders them with its plotting code).

use nalgebra::Vector3;
use tpgp_core::Pose;
use tpgp_core::demo::Demonstration;
use tpgp_core::model::Model;

use super::suite::{Evaluated, Repro};
use crate::synth::{Shift, TaskSet};

/// A figure: panels side by side under one title.
#[derive(Debug, Clone)]
pub struct Figure {
    /// File name inside the output directory (its extension says PNG or SVG).
    pub file: String,
    /// The figure's title.
    pub title: String,
    /// Pixels of each panel (width, height).
    pub panel_size: (u32, u32),
    /// Each panel's own title and contents, left to right.
    pub panels: Vec<(String, Panel)>,
}

/// What one panel shows.
#[derive(Debug, Clone)]
pub enum Panel {
    /// A configuration: its demonstration, the TPGP rollout coloured by relevance, and other
    /// methods' reproductions.
    Paths {
        /// Names of the task frames.
        frame_names: Vec<String>,
        /// The frames of the configuration.
        frames: Vec<Pose>,
        /// The configuration's demonstration.
        demonstration: Vec<Vector3<f64>>,
        /// The TPGP rollout.
        rollout: Vec<Vector3<f64>>,
        /// Relevance weights per rollout point.
        alpha: Vec<Vec<f64>>,
        /// Other methods' reproductions (a baseline, an ablation), one colour each, dashed.
        others: Vec<OtherPath>,
    },
    /// The relevance curves of a model's classifier over phi.
    Relevance(Box<Model>),
}

/// Another method's reproduction as a figure shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct OtherPath {
    /// Legend entry.
    pub label: String,
    /// Line colour, RGB.
    pub colour: [u8; 3],
    /// The path.
    pub points: Vec<Vector3<f64>>,
}

/// Colours of the other methods in the figures.
pub(crate) const BASELINE_ORANGE: [u8; 3] = [255, 127, 14];
pub(crate) const ABLATION_GREY: [u8; 3] = [60, 60, 60];

/// Which reproduction of the first seed a figure panel shows.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Pick {
    Train(usize),
    Test(usize),
    Ood(Shift, usize),
}

impl Pick {
    fn of(self, ev: &Evaluated) -> Option<&Repro> {
        match self {
            Pick::Train(i) => ev.first_train.get(i),
            Pick::Test(i) => ev.first_test.get(i),
            Pick::Ood(s, i) => ev.first_ood.get(&s).and_then(|v| v.get(i)),
        }
    }
}

/// One figure of side-by-side panels: each shows a configuration's demonstration, the TPGP
/// rollout coloured by relevance and other methods' reproductions dashed.
pub(crate) fn paths_figure(
    file: &str,
    title: &str,
    frame_names: &[String],
    panels: &[(String, &Demonstration, Pick)],
    tpgp: &Evaluated,
    others: &[(String, [u8; 3], &Evaluated)],
) -> Figure {
    let mut scenes = Vec::new();
    for (i, (name, demo, pick)) in panels.iter().enumerate() {
        let Some(own) = pick.of(tpgp) else { continue };
        let others = others
            .iter()
            .filter_map(|(label, colour, ev)| {
                pick.of(ev).map(|r| OtherPath {
                    label: label.clone(),
                    colour: *colour,
                    points: r.positions.clone(),
                })
            })
            .collect();
        let panel = Panel::Paths {
            frame_names: frame_names.to_vec(),
            frames: demo.frames().to_vec(),
            demonstration: demo.positions().to_vec(),
            rollout: own.positions.clone(),
            alpha: own.alpha.clone().unwrap_or_default(),
            others,
        };
        let letter = char::from(b'a' + u8::try_from(i % 26).unwrap_or(0));
        scenes.push((format!("({letter}) {name}"), panel));
    }
    Figure { file: file.into(), title: title.into(), panel_size: (700, 700), panels: scenes }
}

/// A figure of relevance curves, one panel per (title, model).
pub(crate) fn relevance_figure(
    file: &str,
    title: &str,
    panels: &[(String, &Model)],
    panel_size: (u32, u32),
) -> Figure {
    Figure {
        file: file.into(),
        title: title.into(),
        panel_size,
        panels: panels
            .iter()
            .map(|(t, m)| (t.clone(), Panel::Relevance(Box::new((*m).clone()))))
            .collect(),
    }
}

/// The usual pair of panels: the first training configuration and held-out configuration `k`.
pub(crate) fn train_test_panels(set: &TaskSet, k: usize) -> Vec<(String, &Demonstration, Pick)> {
    let mut v = Vec::new();
    if let Some(d) = set.train.first() {
        v.push(("training configuration".to_string(), d, Pick::Train(0)));
    }
    if let Some(d) = set.test.get(k) {
        v.push((format!("held-out configuration {k}"), d, Pick::Test(k)));
    }
    v
}

/// Index of the first held-out configuration where `a` succeeds and `b` fails (the kind of
/// case the paper's figures show), else 0.
pub(crate) fn contrast_index(a: &Evaluated, b: &Evaluated, configs: usize) -> usize {
    (0..configs.min(a.first_test.len()).min(b.first_test.len()))
        .find(|&i| a.test[i].success && !b.test[i].success)
        .unwrap_or(0)
}
