//! Streaming correlation with a windowed sinusoid in O(1) per sample.
//!
//! The template is `s_j = w_j sin(ω j T_s)`, `j = 0..N−1`, with a cosine-sum
//! window `w_j = Σ_q a_q e^{iθ_q j}`, `θ_q = 2πq/N` (rectangular: one term;
//! Hann: three). Demodulating the input, `y_n = x_n e^{iωn}`, turns the
//! correlation into sliding sums `S_q(m) = Σ_j e^{iθ_q j} y_{m+j}`, each
//! updated by `S_q(m+1) = e^{−iθ_q}(S_q(m) − y_m + y_{m+N})` (exact, since
//! `e^{iθ_q N} = 1`). Then `Z(m) = e^{−iωm} Σ_q a_q S_q(m) = Σ_j w_j e^{iωj} x_{m+j}`:
//! `Im Z(m)` is the correlation with the template, `|Z(m)|` its envelope. A
//! tap-by-tap correlation costs N multiplies per sample; this costs a few
//! complex operations.

use super::burst::{Burst, BurstWindow};

#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Complex {
    re: f64,
    im: f64,
}

impl Complex {
    fn new(re: f64, im: f64) -> Self {
        Self { re, im }
    }
    fn cis(angle: f64) -> Self {
        let (s, c) = angle.sin_cos();
        Self { re: c, im: s }
    }
    fn mul(self, o: Self) -> Self {
        Self::new(
            self.re * o.re - self.im * o.im,
            self.re * o.im + self.im * o.re,
        )
    }
    fn add(self, o: Self) -> Self {
        Self::new(self.re + o.re, self.im + o.im)
    }
    fn sub(self, o: Self) -> Self {
        Self::new(self.re - o.re, self.im - o.im)
    }
    fn scale(self, k: f64) -> Self {
        Self::new(self.re * k, self.im * k)
    }
    fn conj(self) -> Self {
        Self::new(self.re, -self.im)
    }
}

/// Whether the output is the correlation with the template (lag domain) or
/// the paper's convolution with it (eq. 2, sample domain).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Orientation {
    /// `r(m) = Σ_j s_j x_{m+j}`, reported for lag `m`.
    Correlation,
    /// `C(k) = Σ_j s_j x_{k−j}` (eq. 2), reported for sample `k`.
    Convolution,
}

/// Re-anchor the recursive carrier phasor this often, samples (bounds its
/// rounding drift to ~1e-13).
const REANCHOR: usize = 4096;

/// One output of the correlator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CorrelatorOutput {
    /// Sample or lag index the value belongs to.
    pub index: usize,
    /// Correlation (or convolution) value.
    pub value: f64,
    /// Its squared envelope (squared magnitude of the analytic correlation).
    pub envelope_sq: f64,
    /// Real part of the analytic correlation `Z(m)` (correlation
    /// orientation; `value` is its imaginary part). Near a burst at delay τ,
    /// `arg Z(m) ≈ π/2 + ω(τ/T_s − m)`.
    pub phase_re: f64,
}

/// Streaming sliding correlator. Allocates its ring buffer once.
#[derive(Debug, Clone)]
pub(crate) struct Correlator {
    orientation: Orientation,
    n: usize,
    omega: f64,
    /// Window terms: coefficient `a_q`, the per-sample rotation `e^{−iθ_q}`,
    /// and `θ_q` itself (for the filling phase).
    terms: [(Complex, Complex, f64); 3],
    term_count: usize,
    sums: [Complex; 3],
    ring: Vec<Complex>,
    count: usize,
    slot: usize,
    until_reanchor: usize,
    phasor: Complex,
    step: Complex,
    /// `e^{−iω(N−1)}`: moves the newest phasor back to the output lag.
    back: Complex,
    /// Output phase factor for the convolution orientation, `e^{iω(N−1)}`.
    convolution_phase: Complex,
}

impl Correlator {
    pub(crate) fn new(burst: &Burst, orientation: Orientation) -> Self {
        let n = burst.template_len();
        let omega = core::f64::consts::TAU * burst.carrier_hz / burst.sample_rate_hz;
        let theta = core::f64::consts::TAU / n as f64;
        // Cosine-sum coefficients of w_j (periodic forms, exact recursion).
        let base: [(f64, f64); 3] = match burst.window {
            BurstWindow::Rectangular => [(1.0, 0.0), (0.0, 0.0), (0.0, 0.0)],
            BurstWindow::Hann => [(0.5, 0.0), (-0.25, theta), (-0.25, -theta)],
        };
        let term_count = match burst.window {
            BurstWindow::Rectangular => 1,
            BurstWindow::Hann => 3,
        };
        let mut terms = [(Complex::default(), Complex::default(), 0.0); 3];
        for (slot, &(a, th)) in terms.iter_mut().zip(&base) {
            let coefficient = match orientation {
                Orientation::Correlation => Complex::new(a, 0.0),
                // Reversed window w_{N−1−j} = Σ a_q e^{iθ_q(N−1)} e^{−iθ_q j}:
                // the same terms with θ → −θ and a phase on each coefficient.
                Orientation::Convolution => Complex::cis(th * (n as f64 - 1.0)).scale(a),
            };
            let th = match orientation {
                Orientation::Correlation => th,
                Orientation::Convolution => -th,
            };
            *slot = (coefficient, Complex::cis(-th), th);
        }
        Self {
            orientation,
            n,
            omega,
            terms,
            term_count,
            sums: [Complex::default(); 3],
            ring: vec![Complex::default(); n],
            count: 0,
            slot: 0,
            until_reanchor: 0,
            phasor: Complex::new(1.0, 0.0),
            step: Complex::cis(omega),
            back: Complex::cis(-omega * (n as f64 - 1.0)),
            convolution_phase: Complex::cis(omega * (n as f64 - 1.0)),
        }
    }

    /// Template length N.
    pub(crate) fn len(&self) -> usize {
        self.n
    }

    /// Sum of squared template samples `Σ s_j²` (for noise scaling).
    pub(crate) fn template_energy(burst: &Burst) -> f64 {
        let omega = core::f64::consts::TAU * burst.carrier_hz / burst.sample_rate_hz;
        (0..burst.template_len())
            .map(|j| (burst.window_weight(j) * (omega * j as f64).sin()).powi(2))
            .sum()
    }

    /// Forgets all input.
    pub(crate) fn reset(&mut self) {
        self.sums = [Complex::default(); 3];
        self.ring.iter_mut().for_each(|c| *c = Complex::default());
        self.count = 0;
        self.slot = 0;
        self.until_reanchor = 0;
        self.phasor = Complex::new(1.0, 0.0);
    }

    /// The output completed by the `count`-th sample.
    #[inline(always)]
    fn output(
        orientation: Orientation,
        n: usize,
        term_count: usize,
        count: usize,
        phasor_now: Complex,
        coefficients: &[Complex; 3],
        sums: &[Complex; 3],
    ) -> CorrelatorOutput {
        let mut u = coefficients[0].mul(sums[0]);
        if term_count == 3 {
            u = u
                .add(coefficients[1].mul(sums[1]))
                .add(coefficients[2].mul(sums[2]));
        }
        // Z(m) = e^{−iωm} U(m) = conj(p_k)·e^{iω(N−1)}·U(m).
        let z = u.mul(phasor_now.conj());
        let envelope_sq = z.re * z.re + z.im * z.im;
        match orientation {
            Orientation::Correlation => CorrelatorOutput {
                index: count - n,
                value: z.im,
                envelope_sq,
                phase_re: z.re,
            },
            Orientation::Convolution => CorrelatorOutput {
                index: count - 1,
                value: -z.im,
                envelope_sq,
                phase_re: 0.0,
            },
        }
    }

    /// Feeds one sample; returns the output it completes, if any.
    #[cfg(test)]
    pub(crate) fn push(&mut self, x: f64) -> Option<CorrelatorOutput> {
        let mut result = None;
        self.push_block(&[x], |out| result = Some(out));
        result
    }

    /// Feeds a block of samples, calling `sink` with every output it
    /// completes. State lives in locals for the loop (registers, not memory),
    /// which is most of this function's speed.
    #[inline(always)]
    pub(crate) fn push_block(&mut self, block: &[f64], mut sink: impl FnMut(CorrelatorOutput)) {
        let n = self.n;
        let orientation = self.orientation;
        let omega = self.omega;
        let terms = self.terms;
        let term_count = self.term_count;
        let (step, back, convolution_phase) = (self.step, self.back, self.convolution_phase);
        let mut sums = self.sums;
        let mut phasor = self.phasor;
        let mut count = self.count;
        let mut slot = self.slot;
        let mut until_reanchor = self.until_reanchor;
        let ring = &mut self.ring[..n];
        // Output coefficients with e^{iω(N−1)} folded in: Z(m) = conj(p_k)·Σ_q a'_q S_q.
        // For the convolution, e^{iω(N−1)}·conj(Z) = conj(Z·e^{−iω(N−1)}) is
        // folded in as well, so its value is −Im of the folded product.
        let fold = match orientation {
            Orientation::Correlation => back.conj(),
            Orientation::Convolution => back.conj().mul(convolution_phase.conj()),
        };
        let coefficients = [
            terms[0].0.mul(fold),
            terms[1].0.mul(fold),
            terms[2].0.mul(fold),
        ];
        let (rot1, rot2) = (terms[1].1, terms[2].1);
        let mut rest = block;
        // Filling (the first N samples of a window): e^{iθ_q k} y_k added directly.
        while count < n {
            let Some((&x, tail)) = rest.split_first() else {
                break;
            };
            rest = tail;
            if until_reanchor == 0 {
                phasor = Complex::cis((omega * count as f64) % core::f64::consts::TAU);
                until_reanchor = REANCHOR;
            }
            until_reanchor -= 1;
            let y = phasor.scale(x);
            for q in 0..term_count {
                let weight = Complex::cis(terms[q].2 * count as f64);
                sums[q] = sums[q].add(weight.mul(y));
            }
            ring[slot] = y;
            slot = if slot + 1 == n { 0 } else { slot + 1 };
            let phasor_now = phasor;
            phasor = phasor.mul(step);
            count += 1;
            if count == n {
                sink(Self::output(
                    orientation,
                    n,
                    term_count,
                    count,
                    phasor_now,
                    &coefficients,
                    &sums,
                ));
            }
        }
        for &x in rest {
            if until_reanchor == 0 {
                phasor = Complex::cis((omega * count as f64) % core::f64::consts::TAU);
                until_reanchor = REANCHOR;
            }
            until_reanchor -= 1;
            let y = phasor.scale(x);
            let change = y.sub(ring[slot]);
            // θ₀ = 0: the plain sliding sum needs no rotation.
            sums[0] = sums[0].add(change);
            if term_count == 3 {
                sums[1] = rot1.mul(sums[1].add(change));
                sums[2] = rot2.mul(sums[2].add(change));
            }
            ring[slot] = y;
            slot = if slot + 1 == n { 0 } else { slot + 1 };
            let phasor_now = phasor;
            phasor = phasor.mul(step);
            count += 1;
            sink(Self::output(
                orientation,
                n,
                term_count,
                count,
                phasor_now,
                &coefficients,
                &sums,
            ));
        }
        self.sums = sums;
        self.phasor = phasor;
        self.count = count;
        self.slot = slot;
        self.until_reanchor = until_reanchor;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn template(burst: &Burst) -> Vec<f64> {
        let omega = core::f64::consts::TAU * burst.carrier_hz / burst.sample_rate_hz;
        (0..burst.template_len())
            .map(|j| burst.window_weight(j) * (omega * j as f64).sin())
            .collect()
    }

    fn signal(len: usize) -> Vec<f64> {
        // Deterministic pseudo-random input.
        let mut state = 12345u64;
        (0..len)
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect()
    }

    #[test]
    fn matches_direct_correlation_and_convolution() {
        for window in [BurstWindow::Rectangular, BurstWindow::Hann] {
            let burst = Burst {
                window,
                ..Burst::default()
            };
            let s = template(&burst);
            let n = s.len();
            let x = signal(10_000);
            let mut correlator = Correlator::new(&burst, Orientation::Correlation);
            let mut convolver = Correlator::new(&burst, Orientation::Convolution);
            for (k, &xk) in x.iter().enumerate() {
                if let Some(out) = correlator.push(xk) {
                    let m = out.index;
                    let direct: f64 = (0..n).map(|j| s[j] * x[m + j]).sum();
                    assert_relative_eq!(out.value, direct, epsilon = 1e-9);
                }
                if let Some(out) = convolver.push(xk) {
                    assert_eq!(out.index, k);
                    let direct: f64 = (0..n).map(|j| s[j] * x[k - j]).sum();
                    assert_relative_eq!(out.value, direct, epsilon = 1e-9);
                }
            }
        }
    }
}
