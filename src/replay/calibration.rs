//! Per-pair range calibration: a logged range's bias and scale, taken out
//! before any solver or filter sees it.

/// Per transmitter–receiver pair range calibration: a logged (raw) range
/// becomes `(raw − bias)/(1 + scale)` before any solver or filter sees it.
/// Pairs not listed are used as logged.
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(try_from = "Vec<PairRecord>", into = "Vec<PairRecord>")
)]
pub struct PairCalibration {
    /// `(transmitter index, receiver index, bias m, scale)`.
    entries: Vec<(usize, usize, f64, f64)>,
}

impl PairCalibration {
    /// No calibration.
    #[must_use]
    pub fn none() -> Self {
        Self::default()
    }

    /// Adds (or replaces) the calibration of one pair, by indices.
    ///
    /// # Errors
    /// [`crate::Error::InvalidSetting`] for a non-finite bias or a scale
    /// that is not finite and above −1.
    pub fn set(
        &mut self,
        transmitter: usize,
        receiver: usize,
        bias: f64,
        scale: f64,
    ) -> crate::Result<()> {
        if !bias.is_finite() {
            return Err(crate::Error::InvalidSetting {
                name: "calibration.bias_m",
                value: bias,
            });
        }
        if !(scale.is_finite() && scale > -1.0) {
            return Err(crate::Error::InvalidSetting {
                name: "calibration.scale",
                value: scale,
            });
        }
        self.entries
            .retain(|&(t, r, _, _)| (t, r) != (transmitter, receiver));
        self.entries.push((transmitter, receiver, bias, scale));
        Ok(())
    }

    fn pair(&self, transmitter: usize, receiver: usize) -> (f64, f64) {
        self.entries
            .iter()
            .find(|&&(t, r, _, _)| (t, r) == (transmitter, receiver))
            .map_or((0.0, 0.0), |&(_, _, b, k)| (b, k))
    }

    /// The calibrated range from a raw one, metres.
    #[must_use]
    pub fn apply(&self, transmitter: usize, receiver: usize, raw: f64) -> f64 {
        let (bias, scale) = self.pair(transmitter, receiver);
        (raw - bias) / (1.0 + scale)
    }

    /// The raw range that calibrates to `range`, metres (the inverse of
    /// [`apply`](Self::apply)).
    #[must_use]
    pub fn raw(&self, transmitter: usize, receiver: usize, range: f64) -> f64 {
        let (bias, scale) = self.pair(transmitter, receiver);
        range * (1.0 + scale) + bias
    }
}

/// One calibrated pair as written, by indices; checked by
/// [`PairCalibration::set`] when read.
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct PairRecord {
    transmitter: usize,
    receiver: usize,
    bias_m: f64,
    scale: f64,
}

#[cfg(feature = "serde")]
impl TryFrom<Vec<PairRecord>> for PairCalibration {
    type Error = crate::Error;

    fn try_from(records: Vec<PairRecord>) -> crate::Result<Self> {
        let mut calibration = PairCalibration::none();
        for r in records {
            calibration.set(r.transmitter, r.receiver, r.bias_m, r.scale)?;
        }
        Ok(calibration)
    }
}

#[cfg(feature = "serde")]
impl From<PairCalibration> for Vec<PairRecord> {
    fn from(calibration: PairCalibration) -> Self {
        calibration
            .entries
            .into_iter()
            .map(|(transmitter, receiver, bias_m, scale)| PairRecord {
                transmitter,
                receiver,
                bias_m,
                scale,
            })
            .collect()
    }
}
