//! Any estimator a setup file describes, built and ready to stream, and
//! the list of estimator kinds a setup file and the CLI can name.

use serde::{Deserialize, Serialize};

use super::Setup;
use crate::error::{Error, NameList, Result};
use crate::estimator::{Estimator, NoEstimate, PoseEstimate, Snapshot};
use crate::event::MeasurementEvent;
use crate::geometry::{Body, Transmitter};
use crate::input::{Input, InputKind};
use crate::solver::{Geometric, LeastSquares};
use crate::track::{PaperEkf, PaperEkfConfig, TightEkf, VirtualSensorSource};

/// Declares the estimator kinds in one list: [`FilterKind`] (its names in
/// setup files and on the command line), [`SetupEstimator`] and
/// [`Setup::estimator_of`] come from it. A new kind is its estimator plus
/// one line here and the `Setup` method that builds it from the setup.
macro_rules! estimators {
    ($($(#[doc = $doc:literal])* $kind:ident = $name:literal: $estimator:ty => $build:ident;)*) => {
        /// Which estimator a replay runs, named in a setup file's
        /// `[filter] kind` and by `usat track --filter` as in
        /// [`FilterKind::NAMES`].
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
        #[non_exhaustive]
        pub enum FilterKind {
            $($(#[doc = $doc])* #[serde(rename = $name)] $kind,)*
        }

        impl FilterKind {
            /// Every kind, in the list's order.
            pub const ALL: &[FilterKind] = &[$(FilterKind::$kind,)*];
            /// Their names, in the same order.
            pub const NAMES: &[&str] = &[$($name,)*];

            /// The name a setup file gives it.
            #[must_use]
            pub fn name(self) -> &'static str {
                match self {
                    $(FilterKind::$kind => $name,)*
                }
            }
        }

        /// An estimator built from a setup ([`Setup::estimator`]): kept
        /// concrete, so each kind's own counters stay readable, and an
        /// [`Estimator`] itself.
        // One estimator per run: the variants' sizes do not matter.
        #[allow(clippy::large_enum_variant)]
        #[derive(Debug, Clone)]
        #[non_exhaustive]
        pub enum SetupEstimator {
            $($(#[doc = $doc])* $kind($estimator),)*
        }

        impl SetupEstimator {
            /// Which kind it is.
            #[must_use]
            pub fn kind(&self) -> FilterKind {
                match self {
                    $(SetupEstimator::$kind(_) => FilterKind::$kind,)*
                }
            }

            fn inner(&mut self) -> &mut dyn Estimator {
                match self {
                    $(SetupEstimator::$kind(e) => e,)*
                }
            }

            fn inner_ref(&self) -> &dyn Estimator {
                match self {
                    $(SetupEstimator::$kind(e) => e,)*
                }
            }
        }

        impl Setup {
            /// [`estimator`](Self::estimator) of another kind, with the same
            /// settings where they apply (range noise, covariance form; the
            /// gate and the motion settings for the tight filter; the known
            /// height for the tight filter and the least-squares snapshot).
            ///
            /// ```
            /// use usat::Estimator;
            /// use usat::setup::{FilterKind, Setup};
            /// let setup = Setup::from_toml(include_str!("../../data/sample/setup.toml"))?;
            /// for &kind in FilterKind::ALL {
            ///     assert_eq!(setup.estimator_of(kind)?.kind(), kind);
            /// }
            /// # Ok::<(), usat::Error>(())
            /// ```
            ///
            /// # Errors
            /// As [`estimator`](Self::estimator).
            pub fn estimator_of(&self, kind: FilterKind) -> Result<SetupEstimator> {
                let transmitters = self.transmitters();
                let body = self.body()?;
                Ok(match kind {
                    $(FilterKind::$kind => SetupEstimator::$kind(self.$build(&transmitters, body)?),)*
                })
            }
        }
    };
}

estimators! {
    /// [`TightEkf`](crate::TightEkf).
    Tight = "tight": TightEkf => tight_filter;
    /// [`PaperEkf`](crate::PaperEkf) with virtual sensors from the
    /// geometric fixes (a real robot has no ground-truth sensors).
    Paper = "paper": PaperEkf => paper_filter;
    /// A per-cycle [`Geometric`](crate::Geometric) snapshot.
    Geometric = "geometric": Snapshot<Geometric> => geometric_snapshot;
    /// A per-cycle [`LeastSquares`](crate::LeastSquares) snapshot.
    LeastSquares = "least-squares": Snapshot<LeastSquares> => least_squares_snapshot;
}

impl Default for FilterKind {
    /// The tight filter.
    fn default() -> Self {
        FilterKind::Tight
    }
}

/// The estimator kinds' names, for an unknown one's error.
static FILTER_KINDS: NameList = NameList {
    of: "filter",
    names: FilterKind::NAMES,
};

impl std::str::FromStr for FilterKind {
    type Err = Error;

    /// The kind named as in a setup file (one of [`FilterKind::NAMES`]).
    fn from_str(name: &str) -> Result<Self> {
        FilterKind::ALL
            .iter()
            .copied()
            .find(|kind| kind.name() == name)
            .ok_or_else(|| Error::UnknownName {
                known: &FILTER_KINDS,
                name: name.into(),
            })
    }
}

impl SetupEstimator {
    /// The tight filter, if it is one.
    #[must_use]
    pub fn as_tight(&self) -> Option<&TightEkf> {
        match self {
            SetupEstimator::Tight(f) => Some(f),
            _ => None,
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

    fn tight_filter(&self, transmitters: &[Transmitter], body: Body) -> Result<TightEkf> {
        TightEkf::new(self.tight_config()?, transmitters, body)
    }

    fn paper_filter(&self, transmitters: &[Transmitter], body: Body) -> Result<PaperEkf> {
        let spec = &self.filter;
        let mut config = PaperEkfConfig::default().with_firing_interval(self.firing_interval_s);
        config.sensors = VirtualSensorSource::GeometricFixes;
        config.measurement.range = spec.range_sigma_m;
        // No gate, as the paper: with virtual sensors from moving
        // geometric fixes, a gate rejects the ranges that would
        // correct them (311 mm RMS on the sample, against 20 mm).
        config.covariance_update = spec.covariance_update.into();
        PaperEkf::new(config, transmitters, body)
    }

    fn geometric_snapshot(
        &self,
        transmitters: &[Transmitter],
        body: Body,
    ) -> Result<Snapshot<Geometric>> {
        let solver = Geometric {
            range_sigma: self.filter.range_sigma_m,
            ..Geometric::default()
        };
        Snapshot::new(solver, transmitters, body)
    }

    fn least_squares_snapshot(
        &self,
        transmitters: &[Transmitter],
        body: Body,
    ) -> Result<Snapshot<LeastSquares>> {
        // Planar fixes need every receiver at one body-frame height.
        let known_height = self.filter.known_height_m.zip(body.level_height());
        let solver = LeastSquares {
            range_sigma: self.filter.range_sigma_m,
            known_height: known_height.map(|(h, z0)| h + z0),
            ..LeastSquares::default()
        };
        Snapshot::new(solver, transmitters, body)
    }
}
