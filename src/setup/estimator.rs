//! Any estimator a setup file describes, built and ready to stream.

use super::{FilterKind, Setup};
use crate::error::Result;
use crate::estimator::{Estimator, NoEstimate, PoseEstimate, Snapshot};
use crate::event::MeasurementEvent;
use crate::input::{Input, InputKind};
use crate::solver::{Geometric, LeastSquares};
use crate::track::{PaperEkf, PaperEkfConfig, TightEkf, VirtualSensorSource};

/// An estimator built from a setup ([`Setup::estimator`]): kept concrete,
/// so each kind's own counters stay readable, and an [`Estimator`] itself.
// One estimator per run: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
#[non_exhaustive]
pub enum SetupEstimator {
    /// [`TightEkf`].
    Tight(TightEkf),
    /// [`PaperEkf`] with virtual sensors from the geometric fixes (a real
    /// robot has no ground-truth sensors).
    Paper(PaperEkf),
    /// A per-cycle [`Geometric`] snapshot.
    Geometric(Snapshot<Geometric>),
    /// A per-cycle [`LeastSquares`] snapshot.
    LeastSquares(Snapshot<LeastSquares>),
}

impl SetupEstimator {
    /// Which kind it is.
    #[must_use]
    pub fn kind(&self) -> FilterKind {
        match self {
            SetupEstimator::Tight(_) => FilterKind::Tight,
            SetupEstimator::Paper(_) => FilterKind::Paper,
            SetupEstimator::Geometric(_) => FilterKind::Geometric,
            SetupEstimator::LeastSquares(_) => FilterKind::LeastSquares,
        }
    }

    /// The tight filter, if it is one.
    #[must_use]
    pub fn as_tight(&self) -> Option<&TightEkf> {
        match self {
            SetupEstimator::Tight(f) => Some(f),
            _ => None,
        }
    }

    fn inner(&mut self) -> &mut dyn Estimator {
        match self {
            SetupEstimator::Tight(e) => e,
            SetupEstimator::Paper(e) => e,
            SetupEstimator::Geometric(e) => e,
            SetupEstimator::LeastSquares(e) => e,
        }
    }

    fn inner_ref(&self) -> &dyn Estimator {
        match self {
            SetupEstimator::Tight(e) => e,
            SetupEstimator::Paper(e) => e,
            SetupEstimator::Geometric(e) => e,
            SetupEstimator::LeastSquares(e) => e,
        }
    }
}

impl Estimator for SetupEstimator {
    fn push(&mut self, input: &Input) -> Result<Option<PoseEstimate>> {
        self.inner().push(input)
    }

    fn update(&mut self, event: &MeasurementEvent) -> Result<Option<PoseEstimate>> {
        self.inner().update(event)
    }

    fn accepts(&self, kind: InputKind) -> bool {
        self.inner_ref().accepts(kind)
    }

    fn estimate(&self) -> Option<PoseEstimate> {
        self.inner_ref().estimate()
    }

    fn pose_at(&self, time: f64) -> Result<PoseEstimate> {
        self.inner_ref().pose_at(time)
    }

    fn finish(&mut self) -> Result<Option<PoseEstimate>> {
        self.inner().finish()
    }

    fn no_estimate(&self) -> Option<NoEstimate> {
        self.inner_ref().no_estimate()
    }
}

impl Setup {
    /// The estimator the `[filter]` section names, for the setup's
    /// transmitters and body.
    ///
    /// ```
    /// use usat::Estimator;
    /// use usat::setup::Setup;
    /// let setup = Setup::from_toml(include_str!("../../data/sample/setup.toml"))?;
    /// let mut estimator = setup.estimator()?;
    /// assert!(estimator.estimate().is_none(), "nothing fused yet");
    /// # Ok::<(), usat::Error>(())
    /// ```
    ///
    /// # Errors
    /// Those of the setup's pieces ([`Setup::body`],
    /// [`Setup::propagation_speed`]) and of the estimator's constructor.
    pub fn estimator(&self) -> Result<SetupEstimator> {
        self.estimator_of(self.filter.kind)
    }

    /// [`estimator`](Self::estimator) of another kind, with the same
    /// settings where they apply (range noise, covariance form; the gate and
    /// the motion settings for the tight filter; the known height for the
    /// tight filter and the least-squares snapshot).
    ///
    /// # Errors
    /// As [`estimator`](Self::estimator).
    pub fn estimator_of(&self, kind: FilterKind) -> Result<SetupEstimator> {
        let transmitters = self.transmitters();
        let body = self.body()?;
        let spec = &self.filter;
        Ok(match kind {
            FilterKind::Tight => {
                SetupEstimator::Tight(TightEkf::new(self.tight_config()?, &transmitters, body)?)
            }
            FilterKind::Paper => {
                let mut config =
                    PaperEkfConfig::default().with_firing_interval(self.firing_interval_s);
                config.sensors = VirtualSensorSource::GeometricFixes;
                config.measurement.range = spec.range_sigma_m;
                // No gate, as the paper: with virtual sensors from moving
                // geometric fixes, a gate rejects the ranges that would
                // correct them (311 mm RMS on the sample, against 20 mm).
                config.covariance_update = spec.covariance_update.into();
                SetupEstimator::Paper(PaperEkf::new(config, &transmitters, body)?)
            }
            FilterKind::Geometric => {
                let solver = Geometric {
                    range_sigma: spec.range_sigma_m,
                    ..Geometric::default()
                };
                SetupEstimator::Geometric(Snapshot::new(solver, &transmitters, body)?)
            }
            FilterKind::LeastSquares => {
                // Planar fixes need every receiver at one body-frame height.
                let known_height = spec.known_height_m.zip(body.level_height());
                let solver = LeastSquares {
                    range_sigma: spec.range_sigma_m,
                    known_height: known_height.map(|(h, z0)| h + z0),
                    ..LeastSquares::default()
                };
                SetupEstimator::LeastSquares(Snapshot::new(solver, &transmitters, body)?)
            }
        })
    }
}
