//! The identification: checks on the data, stage 1 (equation error,
//! [`super::linear`]), stage 2 (output error, [`super::refine`]), the
//! restitution fits ([`super::restitution`]) and the identified model.

use super::data::Recording;
use super::linear::{fit_linear, half_width, Estimate, LinearFit, LinearOptions};
use super::refine::{refine, RefineOptions, Refinement};
use super::restitution::{constant, impacts, Impact, RestitutionOptions, MIN_IMPACTS};
use super::spec::{FreeGroups, Param};
use super::weak::noise_level;
use crate::model::{num, Model};

/// All settings.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IdentifyOptions {
    /// Equation-error fit.
    pub linear: LinearOptions,
    /// Output-error refinement.
    pub refine: RefineOptions,
    /// Impact fits.
    pub restitution: RestitutionOptions,
}

/// The result: every free parameter's estimate (or why it is not
/// determined), the impacts, and the model when everything is determined.
#[derive(Clone, Debug, PartialEq)]
pub struct Identification {
    /// Linear parameters, then μ, then restitution coefficients.
    pub estimates: Vec<Estimate>,
    /// Every resolved impact (Fig. 7.5).
    pub impacts: Vec<Impact>,
    /// Impacts used by each constraint's constant ε.
    pub impacts_used: Vec<usize>,
    /// The equation-error fit's statistics.
    pub linear: LinearFit,
    /// The output-error refinement, when it ran.
    pub refinement: Option<Refinement>,
    /// Why the refinement's result was not taken (the equation-error
    /// estimates stand).
    pub refinement_note: Option<String>,
    /// Force noise level per input (N), from the data.
    pub force_noise: Vec<f64>,
    /// Position error per DOF (m) that force noise causes in a simulated
    /// segment (the bound the refinement is adopted under).
    pub input_noise: Vec<f64>,
    /// Position noise level of each degree of freedom (m), from the data.
    pub noise: Vec<f64>,
    /// The identified model (validated), None when a parameter is
    /// undetermined or the model is not valid.
    pub model: Option<Model>,
    /// Why the estimates do not make a valid model (e.g. a negative μ).
    pub model_error: Option<String>,
}

impl Identification {
    /// "name: reason" of each undetermined parameter.
    pub fn undetermined(&self) -> Vec<String> {
        self.estimates.iter().filter_map(|e| e.undetermined.as_ref().map(|r| format!("{}: {}", e.param.name(), r))).collect()
    }
}

/// force_input entry (j, r) as estimated so far (the template's when fixed).
fn smooth_b(template: &Model, estimates: &[Estimate], j: usize, r: usize) -> f64 {
    estimates.iter().find(|e| e.param == Param::ForceInput(j, r)).and_then(|e| e.value).unwrap_or(template.force_input[(j, r)])
}

/// Identifies the parameters of `template` that `groups` frees from
/// `runs` (each with its force set). Errors for unusable data; an
/// undetermined parameter is reported in the result (no model).
pub fn identify(template: &Model, groups: &FreeGroups, runs: &[Recording], opt: &IdentifyOptions) -> Result<Identification, String> {
    if runs.is_empty() {
        return Err("no data: give at least one run".into());
    }
    let n = template.dof();
    let mut noise = vec![0.0f64; n];
    let mut spread = vec![0.0f64; n];
    for run in runs {
        let f = run.f.as_ref().ok_or_else(|| {
            format!("{}: no force columns f1..f{}; record them or give the applied force (--force-sine / --force-const)", run.source, template.num_inputs())
        })?;
        if run.q.len() != n || f.len() != template.num_inputs() || f.iter().any(|c| c.len() != run.len()) {
            return Err(format!("{}: columns do not match the template's {} positions and {} inputs", run.source, n, template.num_inputs()));
        }
        let half = half_width(&opt.linear, run.dt);
        if run.len() < 8 * half + 1 {
            return Err(format!(
                "{}: too short: {} samples ({} s); the fit needs at least {} (four windows of {} s; see --window)",
                run.source,
                run.len(),
                num(run.len() as f64 * run.dt),
                8 * half + 1,
                num(opt.linear.window)
            ));
        }
        for i in 0..n {
            noise[i] = noise[i].max(noise_level(&run.q[i]));
            let mean = run.q[i].iter().sum::<f64>() / run.len() as f64;
            let sd = (run.q[i].iter().map(|x| (x - mean).powi(2)).sum::<f64>() / run.len() as f64).sqrt();
            spread[i] = spread[i].max(sd);
        }
    }
    if (0..n).all(|i| spread[i] <= 20.0 * noise[i]) {
        return Err(format!(
            "no excitation: the positions' standard deviations ({}) are within 20 times their noise level ({}); the runs carry no information on the model",
            spread.iter().map(|&x| num(x)).collect::<Vec<_>>().join(", "),
            noise.iter().map(|&x| num(x)).collect::<Vec<_>>().join(", ")
        ));
    }
    let params = groups.linear_params(template);
    let linear = fit_linear(template, &params, runs, &opt.linear);
    let mut estimates = linear.estimates.clone();
    // Stage 2: the determined parameters refined by simulation.
    let det: Vec<usize> = (0..estimates.len()).filter(|&p| estimates[p].value.is_some()).collect();
    let det_params: Vec<(Param, bool)> = det.iter().map(|&p| (estimates[p].param, estimates[p].tied)).collect();
    let det_values: Vec<f64> = det.iter().map(|&p| estimates[p].value.expect("determined")).collect();
    let mut refinement_note = None;
    // Output error takes the measured force as exact; its noise drives
    // the simulation like an unknown input and biases the fit (errors in
    // variables: D 1.3 % low on the chapter-7 oscillator with the rig's
    // 0.05 N). So the refinement runs only where that input moves the
    // simulated positions by less than their own noise over a segment: a
    // velocity random walk of Δt·M⁻¹B σ_f per step, √(Δt T³/3)·|M⁻¹B σ_f|
    // in position after T (no spring: an upper bound).
    let minv = template.mass.clone().try_inverse().unwrap_or_else(|| nalgebra::DMatrix::zeros(n, n));
    let mut sigma_f = vec![0.0f64; template.num_inputs()];
    for run in runs {
        for (r, col) in run.f.as_ref().expect("checked").iter().enumerate() {
            sigma_f[r] = sigma_f[r].max(noise_level(col));
        }
    }
    let dt = runs.iter().map(|r| r.dt).fold(0.0, f64::max);
    let mut input_noise = vec![0.0; n];
    for (i, v) in input_noise.iter_mut().enumerate() {
        let a: f64 = (0..template.num_inputs())
            .map(|r| ((0..n).map(|j| minv[(i, j)] * smooth_b(template, &estimates, j, r)).sum::<f64>() * sigma_f[r]).powi(2))
            .sum::<f64>()
            .sqrt();
        *v = a * (dt * opt.refine.segment.powi(3) / 3.0).sqrt();
    }
    let clean = (0..n).all(|i| input_noise[i] <= noise[i]);
    if !clean && opt.refine.enabled {
        refinement_note = Some(format!(
            "not run: the force noise ({} N) moves simulated positions by up to {} m over a {} s segment, more than their noise ({} m), which biases output error (errors in variables); the equation-error estimates stand",
            sigma_f.iter().map(|&x| num(x)).collect::<Vec<_>>().join(", "),
            input_noise.iter().map(|&x| num(x)).collect::<Vec<_>>().join(", "),
            num(opt.refine.segment),
            noise.iter().map(|&x| num(x)).collect::<Vec<_>>().join(", ")
        ));
    }
    let refinement = if opt.refine.enabled && clean && !det.is_empty() {
        let r = refine(template, &det_params, &det_values, runs, &opt.refine);
        if r.is_none() {
            refinement_note = Some("no contact-free stretch long enough to simulate".into());
        }
        r
    } else {
        None
    };
    if let Some(r) = &refinement {
        match (&r.converged, &r.std_errors) {
            (Ok(()), Some(se)) => {
                for (a, &p) in det.iter().enumerate() {
                    let e = &mut estimates[p];
                    e.equation_error = Some((e.value.expect("determined"), e.std_error.unwrap_or(f64::NAN)));
                    if se[a] <= 0.5 * r.values[a].abs() {
                        e.value = Some(r.values[a]);
                        e.std_error = Some(se[a]);
                    } else {
                        e.value = None;
                        e.std_error = None;
                        e.undetermined = Some(format!(
                            "its output-error standard error {} exceeds half the fitted value {}",
                            num(se[a]),
                            num(r.values[a])
                        ));
                    }
                }
            }
            (Err(why), _) => refinement_note = Some(format!("did not converge ({}); the equation-error estimates stand", why)),
            (_, None) => refinement_note = Some("singular Jacobian; the equation-error estimates stand".into()),
        }
    }
    // The smooth model the impacts are fitted with.
    let mut smooth = template.clone();
    for e in &estimates {
        if let Some(v) = e.value {
            e.param.set(&mut smooth, v, e.tied);
        }
    }
    let imp = impacts(&smooth, runs, &opt.restitution);
    let mut impacts_used = vec![0; template.num_constraints()];
    if groups.restitution {
        for j in 0..template.num_constraints() {
            let param = Param::Restitution(j);
            let mut e = Estimate { param, tied: false, template: param.get(template), value: None, std_error: None, undetermined: None, equation_error: None };
            match constant(&imp, j, opt.restitution.range) {
                Some((x, se, count)) => {
                    e.value = Some(x);
                    e.std_error = Some(se);
                    impacts_used[j] = count;
                }
                None => {
                    let any = imp.iter().filter(|i| i.constraint == j).count();
                    e.undetermined = Some(match (any, opt.restitution.range) {
                        (0, _) => "no impact on this constraint was resolved in the data".into(),
                        (k, Some((lo, hi))) => format!(
                            "fewer than {} of the {} resolved impacts have a pre-impact speed in [{}, {}] m/s",
                            MIN_IMPACTS,
                            k,
                            num(lo),
                            num(hi)
                        ),
                        (k, None) => format!(
                            "only {} impacts resolved, fewer than {} (rebounds too low against the position noise?)",
                            k, MIN_IMPACTS
                        ),
                    });
                }
            }
            estimates.push(e);
        }
    }
    let (mut model, mut model_error) = (None, None);
    if estimates.iter().all(|e| e.undetermined.is_none()) {
        let mut m = template.clone();
        for e in &estimates {
            e.param.set(&mut m, e.value.expect("determined"), e.tied);
        }
        let text = m.to_toml_string();
        match Model::from_toml_str(&text) {
            Ok(m) => model = Some(m),
            Err(e) => model_error = Some(format!("the identified model is not valid: {}", e)),
        }
    }
    Ok(Identification { estimates, impacts: imp, impacts_used, linear, refinement, refinement_note, force_noise: sigma_f, input_noise, noise, model, model_error })
}
