//! Coverage of the identification's 95 % intervals (issue 14): over seeded noise draws on
//! a fixed experiment with a plant `K_b` the fit is not told, how often each interval
//! contains the truth. The target is 90–99 % per entry.
//!
//! ```text
//! cargo run --release -p flexbase --example identify_coverage [DRAWS]    (default 200)
//! ```
//!
//! Recorded (200 draws, 2026-12-16, `--release`, 2.7 s wall on the shared 2-core VM):
//!
//! ```text
//! paper, base deflection: 200 draws, 0 failed, mean reduced χ² 0.988
//!   K[base_tilt,base_tilt]        97.5 %
//! panda 3-DoF, base deflection, heave offset: 200 draws, 0 failed, mean reduced χ² 1.005
//!   K[base_z,base_z]              91.0 %
//!   K[base_z,base_roll]           93.0 %
//!   K[base_z,base_pitch]          93.5 %
//!   K[base_roll,base_roll]        97.0 %
//!   K[base_roll,base_pitch]       96.0 %
//!   K[base_pitch,base_pitch]      94.0 %
//! panda 3-DoF, tool pose (tracker 0.1 mm, 0.1 mrad): 200 draws, 0 failed, mean reduced χ² 1.001
//!   K[base_z,base_z]              93.0 %
//!   K[base_z,base_roll]           96.0 %
//!   K[base_z,base_pitch]          97.0 %
//!   K[base_roll,base_roll]        97.0 %
//!   K[base_roll,base_pitch]       96.0 %
//!   K[base_pitch,base_pitch]      97.0 %
//! panda 6-DoF, base deflection, surge/sway/yaw held: 200 draws, 0 failed, mean reduced χ² 0.988
//!   K[base_z,base_z]              93.0 %
//!   K[base_z,base_roll]           96.5 %
//!   K[base_z,base_pitch]          93.0 %
//!   K[base_roll,base_roll]        94.5 %
//!   K[base_roll,base_pitch]       92.5 %
//!   K[base_pitch,base_pitch]      90.0 %
//! ```

use flexbase::identify::base_fit::{self, BaseFitSettings};
use flexbase::identify::parameters::{StiffnessParameters, StiffnessStructure};
use flexbase::identify::synth::{self, PostureSampling};
use flexbase::identify::tool_fit::{self, ToolFitSettings};
use flexbase::identify::{StaticPosture, StiffnessFit};
use flexbase::Model;
use nalgebra::{DMatrix, DVector};

fn panda(urdf: &str, overlay: &str) -> Model {
    flexbase::io::model_from_urdf_str(urdf, Some(overlay)).unwrap()
}

fn pulls(model: &Model, count: usize, seed: u64, step: f64) -> Vec<StaticPosture> {
    let mut postures = synth::random_postures(model, count, seed, &PostureSampling::default());
    synth::add_vertical_pulls(model, &mut postures, &[0.0, step, 2.0 * step]);
    postures
}

/// Per parameter, the fraction of draws whose interval holds the truth, and the failures.
fn coverage(
    name: &str,
    draws: u64,
    params: &StiffnessParameters,
    truth: &DMatrix<f64>,
    mut fit: impl FnMut(u64) -> Result<StiffnessFit, String>,
) {
    let mut hits = vec![0usize; params.len()];
    let mut failed = 0;
    let mut chi2 = 0.0;
    for seed in 0..draws {
        match fit(1000 + seed) {
            Ok(f) => {
                chi2 += f.covariance.reduced_chi2;
                for (k, e) in f.parameters.iter().enumerate() {
                    let (i, j) = params.entry(k);
                    if e.lower_95 <= truth[(i, j)] && truth[(i, j)] <= e.upper_95 {
                        hits[k] += 1;
                    }
                }
            }
            Err(e) => {
                failed += 1;
                eprintln!("{name}: draw {seed}: {e}");
            }
        }
    }
    let ok = (draws - failed) as f64;
    println!("{name}: {draws} draws, {failed} failed, mean reduced χ² {:.3}", chi2 / ok.max(1.0));
    for (k, h) in hits.iter().enumerate() {
        println!("  {:<28} {:5.1} %", params.name(k), 100.0 * *h as f64 / ok.max(1.0));
    }
}

fn main() {
    let draws: u64 =
        std::env::args().nth(1).map(|s| s.parse().expect("DRAWS must be a number")).unwrap_or(200);

    // The paper system: plant 25 % softer; IMU 0.1 mrad; 20 postures with 0/50/100 N pulls.
    let model = flexbase::builtin::paper_model();
    let truth = DMatrix::from_element(1, 1, 7500.0);
    let plant = model.with_base(truth.clone(), model.base_damping().clone()).unwrap();
    let postures = pulls(&model, 20, 17, 50.0);
    let params = StiffnessParameters::new(&model, StiffnessStructure::Full, &[]);
    coverage("paper, base deflection", draws, &params, &truth, |seed| {
        let y =
            synth::base_deflections(&plant, &postures, &[1e-4], &DVector::zeros(1), seed).unwrap();
        let settings = BaseFitSettings { noise: vec![1e-4], ..Default::default() };
        base_fit::fit(&model, &params, &postures, &y, &settings).map_err(|e| e.to_string())
    });

    // The Panda on its 3-DoF base: coupled plant K_b; motion capture 0.1 mm / 0.1 mrad with
    // an unknown heave zero; 24 postures with 0/100/200 N pulls.
    let model = panda(
        include_str!("../../../models/panda_mobile_3dof.urdf"),
        include_str!("../../../models/panda_mobile_3dof.overlay.toml"),
    );
    let truth = synth::perturbed_stiffness(model.base_stiffness(), 11, 0.2);
    let plant = model.with_base(truth.clone(), model.base_damping().clone()).unwrap();
    let postures = pulls(&model, 24, 5, 100.0);
    let params = StiffnessParameters::new(&model, StiffnessStructure::Full, &[]);
    coverage("panda 3-DoF, base deflection, heave offset", draws, &params, &truth, |seed| {
        let noise = vec![1e-4; 3];
        let y = synth::base_deflections(
            &plant,
            &postures,
            &noise,
            &DVector::from_vec(vec![0.0123, 0.0, 0.0]),
            seed,
        )
        .unwrap();
        let settings = BaseFitSettings { noise, offsets: vec![0], ..Default::default() };
        base_fit::fit(&model, &params, &postures, &y, &settings).map_err(|e| e.to_string())
    });
    coverage("panda 3-DoF, tool pose (tracker 0.1 mm, 0.1 mrad)", draws, &params, &truth, |seed| {
        let y = synth::tool_poses(&plant, &postures, 1e-4, Some(1e-4), seed).unwrap();
        tool_fit::fit(&model, &params, &postures, &y, &ToolFitSettings::default())
            .map_err(|e| e.to_string())
    });

    // The Panda on its 6-DoF base: coupled plant in heave/roll/pitch, surge/sway/yaw held
    // at the model's values (gravity does not load them), motion capture.
    let model = panda(
        include_str!("../../../models/panda_mobile_6dof.urdf"),
        include_str!("../../../models/panda_mobile_6dof.overlay.toml"),
    );
    let mut truth = model.base_stiffness().clone();
    let block = synth::perturbed_stiffness(&truth.view((2, 2), (3, 3)).into_owned(), 12, 0.2);
    truth.view_mut((2, 2), (3, 3)).copy_from(&block);
    let plant = model.with_base(truth.clone(), model.base_damping().clone()).unwrap();
    let postures = pulls(&model, 24, 6, 100.0);
    let params = StiffnessParameters::new(&model, StiffnessStructure::Full, &[0, 1, 5]);
    coverage("panda 6-DoF, base deflection, surge/sway/yaw held", draws, &params, &truth, |seed| {
        let noise = vec![1e-4; 6];
        let y =
            synth::base_deflections(&plant, &postures, &noise, &DVector::zeros(6), seed).unwrap();
        let settings = BaseFitSettings { noise, ..Default::default() };
        base_fit::fit(&model, &params, &postures, &y, &settings).map_err(|e| e.to_string())
    });
}
