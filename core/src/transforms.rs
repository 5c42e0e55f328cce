//! State transformations of §3.5 that make impact trajectories continuous.
//!
//! - Zhuravlev–Ivanov (3.72)–(3.74) for a 1-DOF system with the constraint
//!   q >= 0 and restitution ε: (s, v) ↦ (q, u) is `zi_to_physical`; its
//!   inverse has two branches (s and −s give the same q), chosen along a
//!   trajectory by continuity in `zi_track`.
//! - Menini's immersion (3.77) of the elastic impact oscillator (3.75)
//!   into R³, where the dynamics is linear (3.78).

use nalgebra::Matrix3;

/// The sign function of (3.73), with sgn(0) = 0.
pub fn sgn(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// R = 1 − (1 − ε)/(1 + ε) sgn(s v) of (3.72).
pub fn zi_r(s: f64, v: f64, eps: f64) -> f64 {
    1.0 - (1.0 - eps) / (1.0 + eps) * sgn(s * v)
}

/// φ⁻¹ of (3.72): q = |s|, u = R v sgn(s).
pub fn zi_to_physical(s: f64, v: f64, eps: f64) -> (f64, f64) {
    (s.abs(), zi_r(s, v, eps) * v * sgn(s))
}

/// The branch `branch` (±1) of φ: s = branch·q and v = branch·u / R, where
/// R > 0 depends only on sgn(u) because sgn(s v) = sgn(u). Needs ε > 0
/// (for ε = 0, R vanishes and rebounding states have no image). A
/// penetration q < 0 left by a time-stepping scheme is taken as q = 0.
pub fn zi_from_physical(q: f64, u: f64, eps: f64, branch: f64) -> (f64, f64) {
    let q = q.max(0.0);
    let r = 1.0 - (1.0 - eps) / (1.0 + eps) * sgn(u);
    (branch * q, branch * u / r)
}

/// Maps a sampled trajectory (q_k, u_k) to (s_k, v_k), taking at every
/// sample the branch nearest (Euclidean in (s, v)) to the previous
/// transformed point, starting on the branch s >= 0. This follows the
/// continuous solution of (3.74) through impacts, where u jumps but
/// (s, v) does not.
pub fn zi_track(q: &[f64], u: &[f64], eps: f64, s_out: &mut [f64], v_out: &mut [f64]) {
    assert!(q.len() == u.len() && s_out.len() == q.len() && v_out.len() == q.len(), "zi_track: slices must have equal lengths");
    let mut branch = 1.0;
    for k in 0..q.len() {
        let (s, v) = zi_from_physical(q[k], u[k], eps, branch);
        if k > 0 {
            let (sp, vp) = (s_out[k - 1], v_out[k - 1]);
            let (s2, v2) = (-s, -v);
            if (s2 - sp).powi(2) + (v2 - vp).powi(2) < (s - sp).powi(2) + (v - vp).powi(2) {
                branch = -branch;
                s_out[k] = s2;
                v_out[k] = v2;
                continue;
            }
        }
        s_out[k] = s;
        v_out[k] = v;
    }
}

/// Right-hand side of the transformed dynamics (3.74):
/// ṡ = R v, v̇ = R⁻¹ sgn(s) f(t, |s|, R v sgn(s)), for du = f dt of (3.70).
pub fn zi_rhs(t: f64, s: f64, v: f64, eps: f64, f: impl Fn(f64, f64, f64) -> f64) -> (f64, f64) {
    let r = zi_r(s, v, eps);
    (r * v, sgn(s) * f(t, s.abs(), r * v * sgn(s)) / r)
}

/// Menini's immersion for the elastic impact oscillator (3.75),
/// m du = −(k q + d u) dt + dP_N with q >= 0 and ε = 1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeniniImmersion {
    /// k̄ = k/m.
    pub kbar: f64,
    /// d̄ = d/m.
    pub dbar: f64,
}

impl MeniniImmersion {
    /// The immersion for mass m, stiffness k and damping d.
    pub fn new(m: f64, k: f64, d: f64) -> MeniniImmersion {
        MeniniImmersion { kbar: k / m, dbar: d / m }
    }

    /// ψ(x) of (3.77): (q², 2qu, 2u² − 2k̄q² − 2d̄qu).
    pub fn psi(&self, q: f64, u: f64) -> [f64; 3] {
        [q * q, 2.0 * q * u, 2.0 * u * u - 2.0 * self.kbar * q * q - 2.0 * self.dbar * q * u]
    }

    /// The generator of the linear transformed dynamics ż = A z (3.78).
    pub fn generator(&self) -> Matrix3<f64> {
        let (k, d) = (self.kbar, self.dbar);
        Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -4.0 * d * k, -(2.0 * d * d + 4.0 * k), -3.0 * d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zi_branches_invert_the_forward_map() {
        for &eps in &[0.05, 0.3, 1.0] {
            for &(q, u) in &[(0.5, 1.2), (0.5, -1.2), (2.0, 0.0), (1e-3, -7.0)] {
                for &b in &[1.0, -1.0] {
                    let (s, v) = zi_from_physical(q, u, eps, b);
                    let (q2, u2) = zi_to_physical(s, v, eps);
                    assert!((q2 - q).abs() <= 1e-15 * q.abs().max(1.0), "eps {} q {} u {} b {}", eps, q, u, b);
                    assert!((u2 - u).abs() <= 1e-14 * u.abs().max(1.0), "eps {} q {} u {} b {}: {}", eps, q, u, b, u2);
                }
            }
        }
    }

    #[test]
    fn zi_glues_a_newton_impact() {
        // Pre- and post-impact states of Newton's law u+ = −ε u− at q = 0+
        // map to the same (s, v) on opposite branches.
        for &eps in &[0.2, 0.5, 1.0] {
            let um = -0.8;
            let (s1, v1) = zi_from_physical(1e-12, um, eps, 1.0);
            let (s2, v2) = zi_from_physical(1e-12, -eps * um, eps, -1.0);
            assert!((s1 - s2).abs() < 1e-11 && (v1 - v2).abs() < 1e-12, "eps {}: {} vs {}", eps, v1, v2);
        }
    }

    #[test]
    fn menini_generator_is_the_time_derivative_of_psi() {
        // d/dt ψ along the smooth flight (q̇ = u, u̇ = −k̄q − d̄u) equals A ψ.
        let im = MeniniImmersion::new(0.7, 40.0, 0.3);
        let a = im.generator();
        for &(q, u) in &[(0.3, -1.0), (1.0, 0.5), (0.0, 2.0)] {
            let h = 1e-6;
            let acc = |q: f64, u: f64| -im.kbar * q - im.dbar * u;
            let z = |t: f64| {
                // second-order Taylor of the flight through (q, u)
                let a0 = acc(q, u);
                let qt = q + u * t + 0.5 * a0 * t * t;
                let ut = u + a0 * t + 0.5 * acc(u, a0) * t * t;
                im.psi(qt, ut)
            };
            let (zp, zm, z0) = (z(h), z(-h), im.psi(q, u));
            let az = a * nalgebra::Vector3::from(z0);
            for i in 0..3 {
                let dz = (zp[i] - zm[i]) / (2.0 * h);
                assert!((dz - az[i]).abs() < 1e-6 * (1.0 + az[i].abs()), "component {}: {} vs {}", i, dz, az[i]);
            }
        }
    }
}
