//! The experiment's truth: Moreau's midpoint scheme with the
//! velocity-dependent restitution of Fig. 7.5 and the optional
//! spring-internal mode.

use crate::model::Model;
use crate::observer::midpoint::MoreauStep;
use nalgebra::DVector;

/// Coefficient of restitution as a function of the pre-impact approach
/// speed v = |γ⁻| (m/s), with the shape of Fig. 7.5: a mild linear slope
/// above 0.2 m/s whose mean over [0.2, 0.5] m/s is ≈ 0.056 (the constant
/// §7.2 identifies there) and a strong rise at small speeds.
///
/// ε(v) = 0.056 − 0.04 (v − 0.35) + 0.35 exp(−v / 0.05), clamped to [0, 0.95].
pub fn restitution_chapter7(v: f64) -> f64 {
    let v = v.abs();
    (0.056 - 0.04 * (v - 0.35) + 0.35 * (-v / 0.05).exp()).clamp(0.0, 0.95)
}

/// Which restitution the truth uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RestitutionLaw {
    /// The model's constant coefficients, seed's law ξ = γ_{k+1} + ε γ_k:
    /// the truth is then exactly Moreau's scheme of the nominal model.
    Nominal,
    /// [`restitution_chapter7`] on approach velocities.
    Chapter7,
}

/// An unmodelled spring-internal (surge) mode of the truth, §7.5: "the
/// impacts are exciting unmodeled spring-internal vibrations, which lead to
/// a superimposed velocity oscillation at a frequency of about 100 Hz",
/// seen in u2. Lumped as a modal mass m_s on a spring k_s and damper c_s
/// attached to DOF `dof` (absolute coordinate x_s). The identified mass of
/// that DOF already contains m_s (the modal analysis of §7.3 sees block and
/// spring move together below the mode), so the truth's block mass is the
/// model's minus m_s: the low-frequency dynamics stay the nominal ones.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpringMode {
    /// Index of the DOF the spring mass hangs on.
    pub dof: usize,
    /// Modal mass m_s (kg).
    pub mass: f64,
    /// Coupling stiffness k_s (N/m).
    pub stiffness: f64,
    /// Coupling damping c_s (N s/m).
    pub damping: f64,
}

impl SpringMode {
    /// The mode for the chapter-7 oscillator, on mass 2. Numbers from
    /// physics, not fitted to any result: a fixed–fixed coil spring's first
    /// surge frequency is ½√(k/m_spring); with k2 = 1004 N/m a spring of
    /// 25 g gives 100 Hz, so m_s = 20 g (≈ 3 % of m2 = 0.696 kg, a plausible
    /// modal share of the springs on block 2). k_s sets the coupled
    /// frequency (1/2π)√(k_s (1/m_s + 1/m_block)) to 100 Hz; damping ratio
    /// ζ = 1 % (steel coil springs are lightly damped):
    /// c_s = 2 ζ ω m_s m_block / (m_s + m_block).
    pub fn chapter7(model: &Model) -> SpringMode {
        let dof = 1.min(model.dof() - 1);
        let m_s = 0.020;
        let m_b = model.mass[(dof, dof)] - m_s;
        let w = 2.0 * std::f64::consts::PI * 100.0;
        let zeta = 0.01;
        SpringMode { dof, mass: m_s, stiffness: w * w / (1.0 / m_s + 1.0 / m_b), damping: 2.0 * zeta * w * m_s * m_b / (m_s + m_b) }
    }

    fn validate(&self, model: &Model) -> Result<(), String> {
        let n = model.dof();
        if self.dof >= n {
            return Err(format!("spring mode on DOF {} but the model has {}", self.dof + 1, n));
        }
        if !(self.mass > 0.0 && self.stiffness > 0.0 && self.damping >= 0.0) {
            return Err("spring mode needs mass > 0, stiffness > 0, damping >= 0".into());
        }
        if !(model.mass[(self.dof, self.dof)] > self.mass) {
            return Err("spring-mode mass must be smaller than the mass of its DOF".into());
        }
        Ok(())
    }
}

/// State of the [`SpringMode`] in the truth and h M_block⁻¹ e_dof.
pub(super) struct SpringState {
    pub(super) mode: SpringMode,
    pub(super) x: f64,
    pub(super) v: f64,
    pub(super) h_minv_col: DVector<f64>,
}

/// Moreau's midpoint scheme with its own gaps and a chosen restitution
/// law: the experiment's truth.
pub struct TruthStepper {
    scheme: MoreauStep,
    law: RestitutionLaw,
    eps: Vec<f64>,
    eps_scale: f64,
    q: DVector<f64>,
    u: DVector<f64>,
    q_m: DVector<f64>,
    u_free: DVector<f64>,
    q_next: DVector<f64>,
    u_next: DVector<f64>,
    gaps: Vec<f64>,
    gamma: Vec<f64>,
    active: Vec<bool>,
    r: Vec<f64>,
    p_n: Vec<f64>,
    p_t: Vec<f64>,
    pub(super) spring: Option<SpringState>,
}

impl TruthStepper {
    /// A truth with step `h` and restitution `law` from (q0, u0).
    pub fn new(model: &Model, h: f64, law: RestitutionLaw, q0: &[f64], u0: &[f64]) -> Result<TruthStepper, String> {
        let n = model.dof();
        let m = model.num_constraints();
        if q0.len() != n || u0.len() != n {
            return Err(format!("initial state needs {} positions and {} velocities", n, n));
        }
        Ok(TruthStepper {
            scheme: MoreauStep::new(model, h)?,
            law,
            eps_scale: 1.0,
            eps: model.constraints.iter().map(|c| c.restitution).collect(),
            q: DVector::from_column_slice(q0),
            u: DVector::from_column_slice(u0),
            q_m: DVector::zeros(n),
            u_free: DVector::zeros(n),
            q_next: DVector::zeros(n),
            u_next: DVector::zeros(n),
            gaps: vec![0.0; m],
            gamma: vec![0.0; m],
            active: vec![false; m],
            r: vec![0.0; m],
            p_n: vec![0.0; m],
            p_t: vec![0.0; model.num_friction()],
            spring: None,
        })
    }

    /// The same truth with the unmodelled [`SpringMode`]: the block mass of
    /// its DOF is reduced by m_s, the spring mass starts relaxed, moving with
    /// the block.
    pub fn with_spring_mode(model: &Model, h: f64, law: RestitutionLaw, q0: &[f64], u0: &[f64], mode: SpringMode) -> Result<TruthStepper, String> {
        mode.validate(model)?;
        let mut block = model.clone();
        block.mass[(mode.dof, mode.dof)] -= mode.mass;
        let mut t = TruthStepper::new(&block, h, law, q0, u0)?;
        let minv = block.mass.clone().cholesky().ok_or("mass matrix is not positive definite")?.inverse();
        t.spring = Some(SpringState { mode, x: q0[mode.dof], v: u0[mode.dof], h_minv_col: minv.column(mode.dof) * h });
        Ok(t)
    }

    /// The same truth with its restitution law multiplied by `scale` >= 0
    /// (capped at 1): a truth whose restitution differs from the model's.
    pub fn with_restitution_scale(mut self, scale: f64) -> Result<TruthStepper, String> {
        if !(scale.is_finite() && scale >= 0.0) {
            return Err(format!("the restitution scale must be a finite number >= 0, not {}", crate::model::num(scale)));
        }
        self.eps_scale = scale;
        Ok(self)
    }

    /// One step with the force f at the step's midpoint; contact set
    /// g_i(q_M) <= 0 as in (3.61).
    pub fn step(&mut self, f: &[f64]) -> Result<(), String> {
        self.scheme.midpoint(&self.q, &self.u, &mut self.q_m);
        self.scheme.contact.gaps(&self.q_m, &mut self.gaps);
        self.scheme.contact.normal_velocities(&self.u, &mut self.gamma);
        for i in 0..self.gaps.len() {
            self.active[i] = self.gaps[i] <= 0.0;
            let g = self.gamma[i];
            self.r[i] = match self.law {
                RestitutionLaw::Nominal => (self.eps_scale * self.eps[i]).min(1.0) * g,
                RestitutionLaw::Chapter7 => (self.eps_scale * restitution_chapter7(g)).min(1.0) * g.min(0.0),
            };
        }
        self.scheme.free_velocity(&self.q_m, &self.u, f, &mut self.u_free);
        // Spring mode: same midpoint rule, coupling force F on the block and
        // −F on the spring mass (momentum conserving).
        let mut f_spring = 0.0;
        if let Some(s) = &self.spring {
            let j = s.mode.dof;
            let x_m = s.x + 0.5 * self.scheme.dt * s.v;
            f_spring = s.mode.stiffness * (x_m - self.q_m[j]) + s.mode.damping * (s.v - self.u[j]);
            self.u_free.axpy(f_spring, &s.h_minv_col, 1.0);
        }
        self.scheme.contact.solve(&self.u_free, &self.active, &self.r, &mut self.u_next, &mut self.p_n, &mut self.p_t)?;
        self.scheme.positions(&self.q, &self.u, &self.u_next, &mut self.q_next);
        if let Some(s) = &mut self.spring {
            let h = self.scheme.dt;
            let v_next = s.v - h * f_spring / s.mode.mass;
            s.x += 0.5 * h * (s.v + v_next);
            s.v = v_next;
        }
        self.q.copy_from(&self.q_next);
        self.u.copy_from(&self.u_next);
        Ok(())
    }

    /// True positions q at the current step.
    pub fn q(&self) -> &[f64] {
        self.q.as_slice()
    }
    /// True velocities u at the current step.
    pub fn u(&self) -> &[f64] {
        self.u.as_slice()
    }
    /// Constraints whose contact law was active in the last step (the
    /// contact "closed" during that step).
    pub fn active(&self) -> &[bool] {
        &self.active
    }
    /// Normal contact velocities Wᵀu of the state before the last step
    /// (computed by that step for its restitution law).
    pub fn pre_step_normal_velocities(&self) -> &[f64] {
        &self.gamma
    }
}
