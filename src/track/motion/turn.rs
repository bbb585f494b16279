//! Sines and cosines of headings, kept in step with small turns.
//!
//! A filter step turns the heading by a few milliradians at most; a library
//! `sin_cos` costs as much as a range update, so the filters carry the
//! heading's sine and cosine and turn them by these series instead.

/// `(sin θ, cos θ)` of a heading.
pub(crate) type SinCos = (f64, f64);

/// `(sin θ, cos θ)` for the small turns within a firing interval: Taylor
/// series below 0.1 rad (error below 3e-19, no library call), the library
/// functions above.
#[inline(always)]
pub(crate) fn small_turn(theta: f64) -> SinCos {
    let t2 = theta * theta;
    if theta.abs() < 1e-3 {
        // Error below θ⁵/120 < 1e-17.
        (
            theta * (1.0 - t2 * (1.0 / 6.0)),
            1.0 - t2 * (0.5 - t2 * (1.0 / 24.0)),
        )
    } else if theta.abs() < 0.1 {
        // Taylor to θ⁹ and θ¹⁰: error below θ¹¹/11! < 3e-19. Horner form
        // with the reciprocals of the factorial ratios (multiplications, not
        // divisions, which would dominate the filter's step).
        let sin = theta
            * (1.0
                - t2 * (1.0 / 6.0)
                    * (1.0
                        - t2 * (1.0 / 20.0)
                            * (1.0 - t2 * (1.0 / 42.0) * (1.0 - t2 * (1.0 / 72.0)))));
        let cos = 1.0
            - t2 * 0.5
                * (1.0
                    - t2 * (1.0 / 12.0)
                        * (1.0
                            - t2 * (1.0 / 30.0)
                                * (1.0 - t2 * (1.0 / 56.0) * (1.0 - t2 * (1.0 / 90.0)))));
        (sin, cos)
    } else {
        theta.sin_cos()
    }
}

/// `(sin, cos)` of `ψ + θ` from those of `ψ` and of `θ`.
#[inline(always)]
pub(crate) fn turn_by((s, c): SinCos, (st, ct): SinCos) -> SinCos {
    (s * ct + c * st, c * ct - s * st)
}

/// `(sin, cos)` of `ψ + θ` from those of `ψ`.
#[inline(always)]
pub(crate) fn rotate(sin_cos: SinCos, theta: f64) -> SinCos {
    turn_by(sin_cos, small_turn(theta))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_turns_match_the_library_in_every_branch() {
        for theta in [0.0, 3e-4, -8e-4, 0.02, -0.07, 0.3, -2.0] {
            let (s, c) = small_turn(theta);
            assert!((s - theta.sin()).abs() < 1e-16, "{theta}");
            assert!((c - theta.cos()).abs() < 1e-16, "{theta}");
        }
        let (s, c) = rotate(0.4f64.sin_cos(), 0.05);
        assert!((s - 0.45f64.sin()).abs() < 1e-15 && (c - 0.45f64.cos()).abs() < 1e-15);
    }
}
