//! The HiREPS dual (`docs/algorithms.md#hireps`; Daniel, Neumann & Peters 2012; the paper's
//! Eq. 19–20), with δ_i = r_i + vᵀΔφ_i, ℓ_io = δ_i/η + (1 + ξ/η) λ_io, m = max ℓ_io,
//! L = m + log((1/N) Σ exp(ℓ_io − m)) and the sums running over (i, o):
//!
//! ```text
//! g(η, ξ, v) = η ε + ξ κ + η L + λ_v ‖v‖²
//! ∂g/∂η = ε + L − (1/η) Σ ŵ_io (δ_i + ξ λ_io),  ∂g/∂ξ = κ + Σ ŵ_io λ_io,  ∂g/∂v = Σ_i (Σ_o ŵ_io) Δφ_i + 2 λ_v v
//! KL = Σ ŵ_io log(N ŵ_io / p̃_io)  (EM form, = ε at the optimum),   cross-entropy = −Σ ŵ_io λ_io
//! ```
//!
//! A responsibility p̃_io = 0 (λ = −∞) is a term of weight exactly 0: it is skipped, never
//! evaluated as exp(−∞·0).
//!
//! The active-set rule for ξ: solve with ξ = 0; if the cross-entropy then exceeds κ (by more than
//! [`KAPPA_SLACK`]), re-solve with ξ free (ξ ∈ [[`XI_MIN`], [`XI_MAX`]]), from the first solution.

use nalgebra::{DMatrix, DVector};

use super::exp::{exp_neg, exp_neg_in_place};
use super::gram::gram;
use super::shared::{
    bellman_errors, check_samples, initial_eta, standardized, weighted_feature_sum,
};
use super::{DualError, DualOptions, DualSolver, DualValue, ETA_MAX, ETA_MIN, XI_MAX, XI_MIN};
use crate::optim::{LbfgsOptions, NewtonOptions, minimize, newton};

/// The entropy bound counts as violated at ξ = 0 when the cross-entropy exceeds κ by more than
/// this (rounding of responsibilities that sum to 1 must not trigger a second solve).
pub const KAPPA_SLACK: f64 = 1e-10;

/// The HiREPS dual of N samples and K options.
#[derive(Debug, Clone, Copy)]
pub struct HiRepsProblem<'a> {
    /// r_i.
    pub rewards: &'a [f64],
    /// Δφ_i, `N × m`.
    pub dphi: &'a DMatrix<f64>,
    /// λ_io = log p̃(o | s_i, a_i), `N × K` (−∞ for p̃ = 0).
    pub log_resp: &'a DMatrix<f64>,
    /// KL bound ε > 0.
    pub epsilon: f64,
    /// Entropy bound κ ≥ 0 (on the expected cross-entropy −Σ ŵ_io λ_io).
    pub kappa: f64,
    /// λ_v ≥ 0.
    pub lambda_v: f64,
}

/// The HiREPS dual at its optimum.
#[derive(Debug, Clone, PartialEq)]
pub struct HiRepsSolution {
    /// η.
    pub eta: f64,
    /// ξ (0 when the entropy bound is not binding).
    pub xi: f64,
    /// v.
    pub v: DVector<f64>,
    /// log d_i = log Σ_o exp(ℓ_io − max ℓ) = δ_i/η + log Σ_o p̃_io^{1+ξ/η} − const.
    pub log_weights: Vec<f64>,
    /// The joint normalised weights ŵ_io, `N × K`.
    pub normalized: DMatrix<f64>,
    /// 1 + ξ/η, the power of the sharpened responsibilities p̃^{1+ξ/η} / Σ_o p̃^{1+ξ/η}.
    pub posterior_power: f64,
    /// KL achieved (EM form), Σ ŵ_io log(N ŵ_io / p̃_io).
    pub kl: f64,
    /// −Σ ŵ_io λ_io (bounded by κ).
    pub cross_entropy: f64,
    /// Mean over samples (unweighted) of the entropy of the sharpened responsibilities.
    pub entropy: f64,
    /// The same mean weighted by ŵ_i = Σ_o ŵ_io.
    pub entropy_weighted: f64,
    /// ‖Σ_i ŵ_i Δφ_i‖∞.
    pub feature_residual: f64,
    /// g at the optimum.
    pub value: f64,
    /// Iterations of the solver over both solves: Newton steps (the default solver) or L-BFGS
    /// iterations.
    pub iterations: usize,
    /// Whether the gradient test of the last solve passed.
    pub converged: bool,
    /// True when the entropy bound was binding at ξ = 0 (so ξ was solved for).
    pub binding: bool,
    /// True when the solver did not converge and its weights broke the KL bound, so η was
    /// minimised alone for a fixed v instead ([`HiRepsProblem::within_kl_bound`]).
    pub kl_fallback: bool,
}

/// The weighted sums of one pass over the samples at (η, ξ, v), unnormalised except `wi`
/// (see [`HiRepsProblem::moments`]).
struct Moments {
    eta: f64,
    xi: f64,
    v: Vec<f64>,
    with_xi: bool,
    /// max ℓ_io.
    m: f64,
    /// Σ exp(ℓ_io − m).
    s: f64,
    ea: f64,
    el: f64,
    eaa: f64,
    eal: f64,
    ell: f64,
    /// ŵ_i = Σ_o exp(ℓ_io − m) / s (empty without value features).
    wi: Vec<f64>,
    /// Σ_o exp(ℓ_io − m) a_io (empty without value features).
    wa: Vec<f64>,
    /// Σ_o exp(ℓ_io − m) λ_io (empty without value features).
    wl: Vec<f64>,
    /// Σ_i ŵ_i Δφ_i.
    ephi: DVector<f64>,
}

/// ℓ_io and m; entries with λ = −∞ are −∞ (weight 0).
struct HiExponents {
    ell: DMatrix<f64>,
    m: f64,
    s: f64,
}

impl HiRepsProblem<'_> {
    fn check(&self) -> Result<(), DualError> {
        check_samples(self.rewards, self.dphi)?;
        if self.log_resp.nrows() != self.rewards.len() || self.log_resp.ncols() == 0 {
            return Err(DualError::ResponsibilityShape {
                rows: self.log_resp.nrows(),
                cols: self.log_resp.ncols(),
                samples: self.rewards.len(),
            });
        }
        if let Some(v) = self
            .log_resp
            .iter()
            .find(|v| v.is_nan() || **v == f64::INFINITY || **v > 1e-9)
        {
            return Err(DualError::LogResponsibility { value: *v });
        }
        for i in 0..self.log_resp.nrows() {
            if self.log_resp.row(i).iter().all(|v| *v == f64::NEG_INFINITY) {
                return Err(DualError::ZeroResponsibility { sample: i });
            }
        }
        Ok(())
    }

    fn exponents(&self, eta: f64, xi: f64, v: &[f64]) -> HiExponents {
        let delta = bellman_errors(self.rewards, self.dphi, v);
        let k = self.log_resp.ncols();
        let power = 1.0 + xi / eta;
        let ell = DMatrix::from_fn(delta.len(), k, |i, o| {
            let lam = self.log_resp[(i, o)];
            if lam == f64::NEG_INFINITY {
                f64::NEG_INFINITY
            } else {
                delta[i] / eta + power * lam
            }
        });
        let m = ell.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut s = 0.0;
        for i in 0..delta.len() {
            for o in 0..k {
                let l = ell[(i, o)];
                if l > f64::NEG_INFINITY {
                    s += exp_neg(l - m);
                }
            }
        }
        HiExponents { ell, m, s }
    }

    /// g(η, ξ, v) and its gradient (one exponential per term, no intermediate matrices).
    pub fn dual(&self, eta: f64, xi: f64, v: &[f64]) -> DualValue {
        let n_s = self.rewards.len();
        let n = n_s as f64;
        let k = self.log_resp.ncols();
        let delta = bellman_errors(self.rewards, self.dphi, v);
        let power = 1.0 + xi / eta;
        let ell = |i: usize, o: usize| {
            let lam = self.log_resp[(i, o)];
            if lam == f64::NEG_INFINITY {
                f64::NEG_INFINITY
            } else {
                delta[i] / eta + power * lam
            }
        };
        let mut m = f64::NEG_INFINITY;
        for o in 0..k {
            for i in 0..n_s {
                m = m.max(ell(i, o));
            }
        }
        // Unnormalised sums; divided by s = Σ exp(ℓ − m) at the end.
        let (mut s, mut wd, mut wl) = (0.0, 0.0, 0.0);
        let mut wi = vec![0.0; n_s];
        for o in 0..k {
            for i in 0..n_s {
                let lam = self.log_resp[(i, o)];
                if lam == f64::NEG_INFINITY {
                    continue;
                }
                let e = exp_neg(delta[i] / eta + power * lam - m);
                s += e;
                wd += e * (delta[i] + xi * lam);
                wl += e * lam;
                wi[i] += e;
            }
        }
        let l = m + (s / n).ln();
        let (wd, wl) = (wd / s, wl / s);
        let mut d_v = weighted_feature_sum(self.dphi, &wi, true) / s;
        let mut reg = 0.0;
        for j in 0..v.len() {
            d_v[j] += 2.0 * self.lambda_v * v[j];
            reg += v[j] * v[j];
        }
        DualValue {
            value: eta * self.epsilon + xi * self.kappa + eta * l + self.lambda_v * reg,
            d_eta: self.epsilon + l - wd / eta,
            d_xi: self.kappa + wl,
            d_v,
        }
    }

    /// The weights and statistics at (η, ξ, v).
    pub fn at(&self, eta: f64, xi: f64, v: &[f64]) -> HiRepsSolution {
        let n_s = self.rewards.len();
        let n = n_s as f64;
        let k = self.log_resp.ncols();
        let e = self.exponents(eta, xi, v);
        let mut normalized = DMatrix::zeros(n_s, k);
        let mut log_weights = Vec::with_capacity(n_s);
        let (mut kl, mut ce, mut h_mean, mut h_weighted) = (0.0, 0.0, 0.0, 0.0);
        let mut wi_all = vec![0.0; n_s];
        for i in 0..n_s {
            // log Σ_o exp(ℓ_io − m), itself shifted by the row maximum.
            let rm = e.ell.row(i).max();
            let rs: f64 = (0..k)
                .map(|o| e.ell[(i, o)])
                .filter(|l| *l > f64::NEG_INFINITY)
                .map(|l| exp_neg(l - rm))
                .sum();
            log_weights.push(rm - e.m + rs.ln());
            let mut h = 0.0;
            let mut wi = 0.0;
            for o in 0..k {
                let lo = e.ell[(i, o)];
                if lo > f64::NEG_INFINITY {
                    let w = exp_neg(lo - e.m) / e.s;
                    normalized[(i, o)] = w;
                    let lam = self.log_resp[(i, o)];
                    wi += w;
                    if w > 0.0 {
                        kl += w * (w.ln() + n.ln() - lam);
                    }
                    ce -= w * lam;
                    // Sharpened responsibility p_new(o|i) = exp(ℓ_io − ℓ_i·max) / rs.
                    let p = exp_neg(lo - rm) / rs;
                    if p > 0.0 {
                        h -= p * p.ln();
                    }
                }
            }
            wi_all[i] = wi;
            h_mean += h / n;
            h_weighted += wi * h;
        }
        let feature_residual = weighted_feature_sum(self.dphi, &wi_all, true).amax();
        HiRepsSolution {
            eta,
            xi,
            v: DVector::from_column_slice(v),
            log_weights,
            normalized,
            posterior_power: 1.0 + xi / eta,
            kl,
            cross_entropy: ce,
            entropy: h_mean,
            entropy_weighted: h_weighted,
            feature_residual,
            value: self.dual(eta, xi, v).value,
            iterations: 0,
            converged: false,
            binding: false,
            kl_fallback: false,
        }
    }

    /// g, its gradient and (when `hessian`) its Hessian in the natural variables (η, ξ, v) —
    /// (η, v) with ξ = 0 held fixed when `with_xi` is false.
    ///
    /// With a_io = δ_i + ξ λ_io the dual is the perspective η F(a/η) of a log-sum-exp, so it is
    /// jointly convex, and its Hessian is (1/η) Cov_ŵ(y_io) of y_io = (−a_io/η, λ_io, Δφ_i)
    /// under the normalised weights ŵ_io (plus 2 λ_v on the v block).
    pub fn derivatives(
        &self,
        eta: f64,
        xi: f64,
        v: &[f64],
        with_xi: bool,
        hessian: bool,
    ) -> (f64, Vec<f64>, Option<DMatrix<f64>>) {
        let moments = self.moments(eta, xi, v, with_xi);
        let (value, grad) = self.value_and_gradient(&moments);
        let h = hessian.then(|| self.hessian(&moments));
        (value, grad, h)
    }

    /// The pass over the samples behind [`HiRepsProblem::derivatives`]: the weighted moments of
    /// a_io and λ_io (the second moments too, which only the Hessian reads: they cost a few
    /// multiplications beside the exponential, and keeping them lets a Newton step take the
    /// Hessian at the point its line search accepted without a second pass).
    fn moments(&self, eta: f64, xi: f64, v: &[f64], with_xi: bool) -> Moments {
        let n_s = self.rewards.len();
        let k = self.log_resp.ncols();
        let m_f = v.len();
        let xi = if with_xi { xi } else { 0.0 };
        let delta = bellman_errors(self.rewards, self.dphi, v);
        let power = 1.0 + xi / eta;
        // δ_i / η once per sample (the same division the exponents always made, K times).
        let scaled: Vec<f64> = delta.iter().map(|d| d / eta).collect();
        let log_resp = self.log_resp.as_slice();
        // m = max ℓ_io over the terms with λ > −∞. A maximum is exact, so eight running maxima
        // (a loop the compiler vectorises) give the bits of one running maximum.
        let mut maxima = [f64::NEG_INFINITY; 8];
        for o in 0..k {
            let lam_col = &log_resp[o * n_s..(o + 1) * n_s];
            let mut lams = lam_col.chunks_exact(8);
            let mut ds = scaled.chunks_exact(8);
            for (lc, dc) in (&mut lams).zip(&mut ds) {
                for ((mx, lam), d) in maxima.iter_mut().zip(lc).zip(dc) {
                    let l = d + power * lam;
                    *mx = if *lam > f64::NEG_INFINITY && l > *mx {
                        l
                    } else {
                        *mx
                    };
                }
            }
            for ((lam, d), mx) in lams.remainder().iter().zip(ds.remainder()).zip(&mut maxima) {
                let l = d + power * lam;
                *mx = if *lam > f64::NEG_INFINITY && l > *mx {
                    l
                } else {
                    *mx
                };
            }
        }
        let m = maxima.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        // Unnormalised moments; divided by s at the end.
        let (mut s, mut ea, mut el, mut eaa, mut eal, mut ell) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        // Per-sample weights are only needed for the value-function features (none in
        // episodic REPS): without features they are neither kept nor allocated.
        let features = m_f > 0;
        let len = if features { n_s } else { 0 };
        let (mut wi, mut wa, mut wl) = (vec![0.0; len], vec![0.0; len], vec![0.0; len]);
        // The exponentials of one option's column first, in a loop of plain arithmetic that the
        // compiler vectorises; then the six sums over the samples in the same order as ever (so
        // the bits do not change); then the per-sample sums, a separate loop of independent
        // entries that the compiler vectorises.
        let mut col_exp = vec![0.0; n_s];
        for o in 0..k {
            // Column o of the column-major N × K matrix.
            let lam_col = &log_resp[o * n_s..(o + 1) * n_s];
            for ((x, d), lam) in col_exp.iter_mut().zip(&scaled).zip(lam_col) {
                // A term of λ = −∞ is skipped below; its argument is replaced by 0 here (a
                // select, not a branch, so that the loop is vectorised).
                let arg = d + power * lam - m;
                *x = if *lam == f64::NEG_INFINITY { 0.0 } else { arg };
            }
            exp_neg_in_place(&mut col_exp);
            for ((lam, d), e) in lam_col.iter().zip(&delta).zip(&col_exp) {
                if *lam == f64::NEG_INFINITY {
                    continue;
                }
                let (lam, e) = (*lam, *e);
                let a = d + xi * lam;
                s += e;
                ea += e * a;
                el += e * lam;
                eaa += e * a * a;
                eal += e * a * lam;
                ell += e * lam * lam;
            }
            if features {
                // A skipped term adds +0 to a sum that starts at +0, which changes no bit.
                for (((((wi, wa), wl), lam), d), e) in wi
                    .iter_mut()
                    .zip(wa.iter_mut())
                    .zip(wl.iter_mut())
                    .zip(lam_col)
                    .zip(&delta)
                    .zip(&col_exp)
                {
                    let keep = *lam > f64::NEG_INFINITY;
                    let a = d + xi * lam;
                    *wi += if keep { *e } else { 0.0 };
                    *wa += if keep { e * a } else { 0.0 };
                    *wl += if keep { e * lam } else { 0.0 };
                }
            }
        }
        for w in wi.iter_mut() {
            *w /= s;
        }
        let ephi = weighted_feature_sum(self.dphi, &wi, features);
        Moments {
            eta,
            xi,
            v: v.to_vec(),
            with_xi,
            m,
            s,
            ea,
            el,
            eaa,
            eal,
            ell,
            wi,
            wa,
            wl,
            ephi,
        }
    }

    /// g and its gradient from the moments of [`HiRepsProblem::moments`].
    fn value_and_gradient(&self, mo: &Moments) -> (f64, Vec<f64>) {
        let n = self.rewards.len() as f64;
        let (eta, xi, v) = (mo.eta, mo.xi, &mo.v);
        let l = mo.m + (mo.s / n).ln();
        let (ea, el) = (mo.ea / mo.s, mo.el / mo.s);
        let reg: f64 = v.iter().map(|x| x * x).sum();
        let value = eta * self.epsilon + xi * self.kappa + eta * l + self.lambda_v * reg;
        let mut grad = vec![self.epsilon + l - ea / eta];
        if mo.with_xi {
            grad.push(self.kappa + el);
        }
        grad.extend(
            mo.ephi
                .iter()
                .zip(v)
                .map(|(e, x)| e + 2.0 * self.lambda_v * x),
        );
        (value, grad)
    }

    /// The Hessian from the moments of [`HiRepsProblem::moments`].
    fn hessian(&self, mo: &Moments) -> DMatrix<f64> {
        let (eta, s, ephi) = (mo.eta, mo.s, &mo.ephi);
        let m_f = mo.v.len();
        let features = m_f > 0;
        let (ea, el) = (mo.ea / s, mo.el / s);
        let (eaa, eal, ell) = (mo.eaa / s, mo.eal / s, mo.ell / s);
        let wa: Vec<f64> = mo.wa.iter().map(|w| w / s).collect();
        let wl: Vec<f64> = mo.wl.iter().map(|w| w / s).collect();
        let wi = &mo.wi;
        let off = if mo.with_xi { 2 } else { 1 };
        let dim = off + m_f;
        let mut h = DMatrix::zeros(dim, dim);
        // E[y yᵀ] − E[y] E[y]ᵀ, y = (b = −a/η, λ, Δφ).
        let (eb, ebb) = (-ea / eta, eaa / (eta * eta));
        h[(0, 0)] = ebb - eb * eb;
        let ebphi = weighted_feature_sum(self.dphi, &wa, features) / -eta;
        if mo.with_xi {
            let ebl = -eal / eta;
            h[(0, 1)] = ebl - eb * el;
            h[(1, 0)] = h[(0, 1)];
            h[(1, 1)] = ell - el * el;
            let elphi = weighted_feature_sum(self.dphi, &wl, features);
            for j in 0..m_f {
                let c = elphi[j] - el * ephi[j];
                h[(1, off + j)] = c;
                h[(off + j, 1)] = c;
            }
        }
        for j in 0..m_f {
            let c = ebphi[j] - eb * ephi[j];
            h[(0, off + j)] = c;
            h[(off + j, 0)] = c;
        }
        if features {
            // Σ_i ŵ_i Δφ_i Δφ_iᵀ as one matrix product (the dominant cost: N m²).
            let sw: Vec<f64> = wi.iter().map(|w| w.sqrt()).collect();
            // √ŵ_i Δφ_i, written in one pass over the column-major storage, column by column,
            // into uninitialised capacity (no zeroing first). The columns are slices, whose
            // zipped iterator has an exact length, so that `extend` is a vectorised loop;
            // nalgebra's element iterator is not.
            let (n_s, m_cols) = self.dphi.shape();
            let mut scaled_data = Vec::with_capacity(n_s * m_cols);
            for col in self.dphi.as_slice().chunks_exact(n_s) {
                scaled_data.extend(col.iter().zip(&sw).map(|(x, r)| x * r));
            }
            let scaled = DMatrix::from_vec(n_s, m_cols, scaled_data);
            let second = gram(&scaled);
            for a in 0..m_f {
                for b in 0..m_f {
                    h[(off + a, off + b)] = second[(a, b)] - ephi[a] * ephi[b];
                }
            }
        }
        h /= eta;
        for j in 0..m_f {
            h[(off + j, off + j)] += 2.0 * self.lambda_v;
        }
        h
    }

    /// Newton on (η, \[ξ,\] v) from `x0` (natural variables), within the bounds of η and ξ.
    pub(super) fn newton_solve(
        &self,
        x0: &[f64],
        with_xi: bool,
        options: &DualOptions,
    ) -> crate::optim::LbfgsResult {
        let m = self.dphi.ncols();
        let off = if with_xi { 2 } else { 1 };
        let mut lower = vec![ETA_MIN];
        let mut upper = vec![ETA_MAX];
        if with_xi {
            lower.push(XI_MIN);
            upper.push(XI_MAX);
        }
        lower.extend(std::iter::repeat_n(f64::NEG_INFINITY, m));
        upper.extend(std::iter::repeat_n(f64::INFINITY, m));
        // The moments of the last point: Newton asks for the Hessian at the point its line
        // search has just evaluated, which then costs no second pass over the samples.
        let mut last: Option<(Vec<f64>, Moments)> = None;
        newton(
            |x: &[f64], hess: bool| {
                let entry = match last.take() {
                    Some((y, mo))
                        if y.len() == x.len()
                            && y.iter().zip(x).all(|(a, b)| a.to_bits() == b.to_bits()) =>
                    {
                        (y, mo)
                    }
                    _ => {
                        let xi = if with_xi { x[1] } else { 0.0 };
                        (x.to_vec(), self.moments(x[0], xi, &x[off..], with_xi))
                    }
                };
                let (value, grad) = self.value_and_gradient(&entry.1);
                let h = hess.then(|| self.hessian(&entry.1));
                last = Some(entry);
                (value, grad, h)
            },
            x0,
            &lower,
            &upper,
            &NewtonOptions {
                tolerance: options.tolerance,
                max_iterations: options.max_iterations,
                ..NewtonOptions::default()
            },
        )
    }

    /// Minimises the dual with the active-set rule for ξ (on the [`standardized`] returns; the
    /// solution is mapped back).
    pub fn solve(&self, options: &DualOptions) -> Result<HiRepsSolution, DualError> {
        self.check()?;
        let (rewards, shift, sigma) = standardized(self.rewards);
        let standard = HiRepsProblem {
            rewards: &rewards,
            lambda_v: self.lambda_v * sigma,
            ..*self
        };
        let mut sol = standard.within_kl_bound(standard.solve_standardized(options)?);
        sol.eta *= sigma;
        sol.xi *= sigma;
        sol.v *= sigma;
        sol.value = shift + sigma * sol.value;
        Ok(sol)
    }

    fn solve_standardized(&self, options: &DualOptions) -> Result<HiRepsSolution, DualError> {
        let (eta_min, eta_max) = (ETA_MIN, ETA_MAX);
        let (xi_min, xi_max) = (XI_MIN, XI_MAX);
        let m = self.dphi.ncols();
        if options.solver == DualSolver::Newton {
            let mut x0 = vec![initial_eta(self.rewards, self.epsilon)];
            x0.extend(std::iter::repeat_n(0.0, m));
            let r1 = self.newton_solve(&x0, false, options);
            let first = self.at(r1.x[0], 0.0, &r1.x[1..]);
            if first.cross_entropy <= self.kappa + KAPPA_SLACK {
                return Ok(HiRepsSolution {
                    iterations: r1.iterations,
                    converged: r1.converged,
                    ..first
                });
            }
            let eta1 = r1.x[0];
            let mut x0 = vec![eta1, eta1.clamp(XI_MIN, XI_MAX)];
            x0.extend_from_slice(&r1.x[1..]);
            let r2 = self.newton_solve(&x0, true, options);
            let sol = self.at(r2.x[0], r2.x[1], &r2.x[2..]);
            return Ok(HiRepsSolution {
                iterations: r1.iterations + r2.iterations,
                converged: r2.converged,
                binding: true,
                ..sol
            });
        }
        let lbfgs = LbfgsOptions {
            tolerance: options.tolerance,
            max_iterations: options.max_iterations,
            memory: 10,
        };
        // Stage 1: ξ = 0, variables (log η, v).
        let mut x0 = vec![initial_eta(self.rewards, self.epsilon).ln()];
        x0.extend(std::iter::repeat_n(0.0, m));
        let mut lower = vec![eta_min.ln()];
        lower.extend(std::iter::repeat_n(f64::NEG_INFINITY, m));
        let mut upper = vec![eta_max.ln()];
        upper.extend(std::iter::repeat_n(f64::INFINITY, m));
        let r1 = minimize(
            |x: &[f64]| {
                let eta = x[0].exp();
                let d = self.dual(eta, 0.0, &x[1..]);
                let mut g = vec![d.d_eta * eta];
                g.extend(d.d_v.iter());
                (d.value, g)
            },
            |x: &[f64]| {
                let mut s = vec![x[0].exp()];
                s.extend(std::iter::repeat_n(1.0, m));
                s
            },
            &x0,
            &lower,
            &upper,
            &lbfgs,
        );
        let first = self.at(r1.x[0].exp(), 0.0, &r1.x[1..]);
        if first.cross_entropy <= self.kappa + KAPPA_SLACK {
            return Ok(HiRepsSolution {
                iterations: r1.iterations,
                converged: r1.converged,
                ..first
            });
        }
        // Stage 2: ξ = e^ζ free, variables (log η, ζ, v), from the first solution with ξ₀ = η.
        let eta1 = r1.x[0].exp();
        let mut x0 = vec![r1.x[0], eta1.clamp(xi_min, xi_max).ln()];
        x0.extend_from_slice(&r1.x[1..]);
        let mut lower = vec![eta_min.ln(), xi_min.ln()];
        lower.extend(std::iter::repeat_n(f64::NEG_INFINITY, m));
        let mut upper = vec![eta_max.ln(), xi_max.ln()];
        upper.extend(std::iter::repeat_n(f64::INFINITY, m));
        let r2 = minimize(
            |x: &[f64]| {
                let (eta, xi) = (x[0].exp(), x[1].exp());
                let d = self.dual(eta, xi, &x[2..]);
                let mut g = vec![d.d_eta * eta, d.d_xi * xi];
                g.extend(d.d_v.iter());
                (d.value, g)
            },
            |x: &[f64]| {
                let mut s = vec![x[0].exp(), x[1].exp()];
                s.extend(std::iter::repeat_n(1.0, m));
                s
            },
            &x0,
            &lower,
            &upper,
            &lbfgs,
        );
        let sol = self.at(r2.x[0].exp(), r2.x[1].exp(), &r2.x[2..]);
        Ok(HiRepsSolution {
            iterations: r1.iterations + r2.iterations,
            converged: r2.converged,
            binding: true,
            ..sol
        })
    }
}
