//! Bytes as a model file. A model that loads must also build a policy and take steps
//! without panicking: loading promises that sizes are consistent.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use nalgebra::Vector3;
use tpgp_core::model::Model;
use tpgp_core::policy::{Policy, StepInput};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(model) = Model::from_json(text, Path::new("fuzz.json")) else { return };
    let Ok(policy) = Policy::new(&model) else { return };
    let frames = vec![tpgp_core::Pose::identity(); model.frames()];
    let mut ws = policy.workspace();
    let mut out = policy.output();
    let mut p = Vector3::new(0.1, -0.2, 0.0);
    let mut phi = 0.0;
    for _ in 0..5 {
        if policy.step(&mut ws, &StepInput { position: p, frames: &frames, phi }, &mut out).is_err()
        {
            return;
        }
        p += out.displacement();
        phi = out.phi();
    }
});
