//! Partitions of the scheduling variables into modes, and the trapezoidal salience (6)–(7).
//!
//! An [`Axis`] splits one scheduling variable by boundaries `Z_1 < … < Z_{Nz−1}` into `Nz` zones;
//! a [`Partition`] is the grid of one or more axes (Remark 3 of the paper), whose cells are the
//! modes. Zones and modes are indexed from 0 here: the paper's mode `m` is index `m − 1`; messages
//! number them from 1, as the paper and the fit summary do.

use serde::{Deserialize, Serialize};

use crate::text::Short;
use mmnarx_core::schedule::{self as core, ZoneAxis, zone_bounds};
use thiserror::Error;

/// Everything that can be wrong with a partition or with the values passed to it.
///
/// Boundaries are named `Z_1, Z_2, …` in messages, as in the paper.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PartitionError {
    /// An axis was given no boundaries, so it would have a single mode.
    #[error("axis '{column}' has no boundaries: give at least one to split it into two modes")]
    NoBoundaries {
        /// The scheduling variable.
        column: String,
    },
    /// A boundary is NaN or infinite.
    #[error(
        "boundary Z_{index} of '{column}' is {}: boundaries must be finite numbers",
        Short(*.value)
    )]
    NonFiniteBoundary {
        /// The scheduling variable.
        column: String,
        /// 1-based number of the boundary, as in `Z_m`.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A boundary is smaller than the one before it.
    #[error(
        "boundaries of '{column}' must increase: Z_{index} = {} comes after Z_{} = {}",
        Short(*.value),
        index - 1,
        Short(*.previous)
    )]
    Unsorted {
        /// The scheduling variable.
        column: String,
        /// 1-based number of the boundary that is too small.
        index: usize,
        /// The boundary before it.
        previous: f64,
        /// The boundary itself.
        value: f64,
    },
    /// Two consecutive boundaries are equal, which would make an empty zone.
    #[error(
        "boundary {} of '{column}' is given twice (Z_{} and Z_{index})",
        Short(*.value),
        index - 1
    )]
    Duplicate {
        /// The scheduling variable.
        column: String,
        /// 1-based number of the second copy.
        index: usize,
        /// The repeated boundary.
        value: f64,
    },
    /// The buffer `Δ_Z` is zero, negative or not finite.
    #[error("buffer {} of '{column}' must be a positive finite number", Short(*.buffer))]
    InvalidBuffer {
        /// The scheduling variable.
        column: String,
        /// The offending buffer.
        buffer: f64,
    },
    /// The buffer is not below the width of the narrowest interior zone.
    #[error(
        "buffer {} of '{column}' is not below the narrowest zone width {} (zone [{}, {}])",
        Short(*.buffer),
        Short(*.width),
        Short(*.lo),
        Short(*.hi)
    )]
    BufferTooWide {
        /// The scheduling variable.
        column: String,
        /// The offending buffer.
        buffer: f64,
        /// Width of the narrowest interior zone.
        width: f64,
        /// Lower boundary of that zone.
        lo: f64,
        /// Upper boundary of that zone.
        hi: f64,
    },
    /// A partition was given no axes.
    #[error("a partition needs at least one scheduling variable (axis)")]
    NoAxes,
    /// Two axes schedule on the same variable.
    #[error("scheduling variable '{column}' appears on two axes of the partition")]
    DuplicateColumn {
        /// The repeated scheduling variable.
        column: String,
    },
    /// The grid has more cells than a `usize` can count.
    #[error("the grid of {axes} axes has more modes than can be counted")]
    TooManyModes {
        /// Number of axes.
        axes: usize,
    },
    /// A slice has the wrong length.
    #[error("expected {expected} {what}, got {found}")]
    WrongLength {
        /// What the slice holds, e.g. "schedule values (one per axis)".
        what: &'static str,
        /// The length required.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// A scheduling value is NaN, so it lies in no zone.
    #[error("the value of scheduling variable '{column}' is NaN")]
    NotANumber {
        /// The scheduling variable.
        column: String,
    },
    /// A mode index beyond the last mode.
    #[error(
        "mode {} does not exist: there are {modes} modes, numbered from 1",
        .mode.saturating_add(1)
    )]
    ModeOutOfRange {
        /// The index asked for (from 0; messages number modes from 1).
        mode: usize,
        /// Number of modes.
        modes: usize,
    },
    /// A zone index beyond the last zone of its axis.
    #[error(
        "zone {} of '{column}' does not exist: it has {zones} zones, numbered from 1",
        .zone.saturating_add(1)
    )]
    ZoneOutOfRange {
        /// The scheduling variable.
        column: String,
        /// The index asked for.
        zone: usize,
        /// Number of zones of that axis.
        zones: usize,
    },
    /// A hysteresis band is negative or not finite.
    #[error("hysteresis band {band} of '{column}' must be a finite number ≥ 0")]
    InvalidBand {
        /// The scheduling variable.
        column: String,
        /// The offending band.
        band: f64,
    },
    /// Automatic boundaries were asked for no values at all.
    #[error("no values to place boundaries on")]
    NoValues,
    /// A value given to the automatic boundaries is NaN or infinite.
    #[error("value {value} at position {index} is not finite")]
    NonFiniteValue {
        /// 0-based position in the input.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// Fewer than two modes were asked for.
    #[error("{modes} modes asked for: a partition needs at least 2")]
    TooFewModes {
        /// The number asked for.
        modes: usize,
    },
    /// The data has fewer distinct values than modes.
    #[error("only {distinct} distinct values, fewer than the {modes} modes asked for")]
    TooFewDistinct {
        /// Distinct values in the data.
        distinct: usize,
        /// Modes asked for.
        modes: usize,
    },
    /// Two cluster centres are so close that no boundary fits strictly between their neighbours.
    #[error("clusters centred at {lower} and {upper} are too close to put a boundary between them")]
    Inseparable {
        /// The lower centre.
        lower: f64,
        /// The upper centre.
        upper: f64,
    },
}

/// Checks that boundaries are present, finite and strictly increasing.
fn check_boundaries(column: &str, boundaries: &[f64]) -> Result<(), PartitionError> {
    if boundaries.is_empty() {
        return Err(PartitionError::NoBoundaries {
            column: column.to_owned(),
        });
    }
    if let Some((i, &value)) = boundaries.iter().enumerate().find(|(_, z)| !z.is_finite()) {
        return Err(PartitionError::NonFiniteBoundary {
            column: column.to_owned(),
            index: i + 1,
            value,
        });
    }
    for (i, (previous, value)) in pairs(boundaries).enumerate() {
        // `i + 2` is the 1-based number of `value`.
        if value == previous {
            return Err(PartitionError::Duplicate {
                column: column.to_owned(),
                index: i + 2,
                value,
            });
        }
        if value < previous {
            return Err(PartitionError::Unsorted {
                column: column.to_owned(),
                index: i + 2,
                previous,
                value,
            });
        }
    }
    Ok(())
}

/// Consecutive pairs `(Z_{m−1}, Z_m)` of boundaries: the interior zones.
fn pairs(boundaries: &[f64]) -> impl Iterator<Item = (f64, f64)> + '_ {
    boundaries
        .iter()
        .copied()
        .zip(boundaries.iter().copied().skip(1))
}

/// The narrowest interior zone `(lo, hi)` of valid boundaries, if there is an interior zone.
fn narrowest_zone(boundaries: &[f64]) -> Option<(f64, f64)> {
    pairs(boundaries).reduce(|best, z| if z.1 - z.0 < best.1 - best.0 { z } else { best })
}

/// A rule that always gives a valid buffer `Δ_Z` for valid boundaries.
///
/// * Two or more boundaries: a quarter of the narrowest interior zone, `Δ_Z = ¼ min(Z_m − Z_{m−1})`,
///   so that the middle half of every zone belongs to that zone alone (the neighbours' ramps of (6)
///   reach at most a quarter into it from each side).
/// * One boundary (no interior zone): a tenth of the data range `data_max − data_min`; if that is
///   not a positive finite number, a tenth of `max(|Z_1|, 1)`.
///
/// The result passes [`Axis::new`] whenever the boundaries do, except for zones only a few ulps
/// wide (a quarter of the smallest subnormal rounds to 0). For invalid boundaries the value has no
/// meaning, and [`Axis::new`] reports what is wrong with them.
///
/// ```
/// use mmnarx::schedule::partition::{default_buffer, Axis};
/// let z = vec![30.0, 60.0, 120.0];
/// assert_eq!(default_buffer(&z, 0.0, 200.0), 7.5);
/// assert_eq!(default_buffer(&[50.0], 0.0, 200.0), 20.0);
/// assert!(Axis::new("torque", z.clone(), default_buffer(&z, 0.0, 200.0)).is_ok());
/// ```
pub fn default_buffer(boundaries: &[f64], data_min: f64, data_max: f64) -> f64 {
    match narrowest_zone(boundaries) {
        // Quartering each end first cannot overflow, even for zones wider than f64::MAX.
        Some((lo, hi)) => hi / 4.0 - lo / 4.0,
        None => {
            let from_data = (data_max - data_min) / 10.0;
            if from_data.is_finite() && from_data > 0.0 {
                from_data
            } else {
                boundaries.first().map_or(1.0, |z| z.abs().max(1.0)) / 10.0
            }
        }
    }
}

/// One scheduling variable split into zones by boundaries `Z_1 < … < Z_{Nz−1}`, with the buffer
/// `Δ_Z` of the salience (6).
///
/// Always valid: [`Axis::new`] checks the invariants, and so does deserialisation (a corrupt model
/// file gives the same [`PartitionError`] as a bad constructor call).
///
/// ```
/// use mmnarx::schedule::partition::Axis;
/// let axis = Axis::new("torque", vec![30.0, 60.0, 120.0], 10.0)?;
/// let json = serde_json::to_string(&axis).unwrap();
/// assert_eq!(serde_json::from_str::<Axis>(&json).unwrap(), axis);
/// let corrupt = r#"{"column":"torque","boundaries":[60.0,30.0],"buffer":10.0}"#;
/// assert!(serde_json::from_str::<Axis>(corrupt).is_err());
/// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "AxisFile")]
pub struct Axis {
    column: String,
    boundaries: Vec<f64>,
    buffer: f64,
}

/// The unchecked shape of an [`Axis`] in a file, validated by `Axis::new` on the way in.
#[derive(Deserialize)]
struct AxisFile {
    column: String,
    boundaries: Vec<f64>,
    buffer: f64,
}

impl TryFrom<AxisFile> for Axis {
    type Error = PartitionError;
    fn try_from(file: AxisFile) -> Result<Self, Self::Error> {
        Axis::new(file.column, file.boundaries, file.buffer)
    }
}

/// The axis as the controller core reads it.
impl ZoneAxis for Axis {
    fn boundaries(&self) -> &[f64] {
        &self.boundaries
    }
    fn buffer(&self) -> f64 {
        self.buffer
    }
}

impl Axis {
    /// Builds the axis of scheduling variable `column` with boundaries `Z_1 < … < Z_{Nz−1}` and
    /// buffer `Δ_Z`, checking the conditions of (6): boundaries finite and strictly
    /// increasing, `0 < Δ_Z < min_{m} (Z_m − Z_{m−1})` over the interior zones; with one boundary
    /// (no interior zone) only `Δ_Z > 0`.
    ///
    /// ```
    /// use mmnarx::schedule::partition::{Axis, PartitionError};
    /// assert!(Axis::new("torque", vec![30.0, 60.0, 120.0], 10.0).is_ok());
    /// let err = Axis::new("torque", vec![30.0, 50.0, 60.0], 12.0).unwrap_err();
    /// assert_eq!(
    ///     err.to_string(),
    ///     "buffer 12 of 'torque' is not below the narrowest zone width 10 (zone [50, 60])"
    /// );
    /// ```
    pub fn new(
        column: impl Into<String>,
        boundaries: Vec<f64>,
        buffer: f64,
    ) -> Result<Self, PartitionError> {
        let column = column.into();
        check_boundaries(&column, &boundaries)?;
        if !(buffer.is_finite() && buffer > 0.0) {
            return Err(PartitionError::InvalidBuffer { column, buffer });
        }
        if let Some((lo, hi)) = narrowest_zone(&boundaries) {
            let width = hi - lo;
            if buffer >= width {
                return Err(PartitionError::BufferTooWide {
                    column,
                    buffer,
                    width,
                    lo,
                    hi,
                });
            }
        }
        Ok(Self {
            column,
            boundaries,
            buffer,
        })
    }

    /// The scheduling variable's column name.
    ///
    /// ```
    /// # use mmnarx::schedule::partition::Axis;
    /// assert_eq!(Axis::new("speed", vec![2000.0], 100.0)?.column(), "speed");
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn column(&self) -> &str {
        &self.column
    }

    /// The boundaries `Z_1 < … < Z_{Nz−1}`.
    ///
    /// ```
    /// # use mmnarx::schedule::partition::Axis;
    /// assert_eq!(Axis::new("speed", vec![1000.0, 2000.0], 100.0)?.boundaries(), &[1000.0, 2000.0]);
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn boundaries(&self) -> &[f64] {
        &self.boundaries
    }

    /// The buffer `Δ_Z` of (6).
    ///
    /// ```
    /// # use mmnarx::schedule::partition::Axis;
    /// assert_eq!(Axis::new("speed", vec![2000.0], 100.0)?.buffer(), 100.0);
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn buffer(&self) -> f64 {
        self.buffer
    }

    /// The number of zones `Nz` = number of boundaries + 1.
    ///
    /// ```
    /// # use mmnarx::schedule::partition::Axis;
    /// assert_eq!(Axis::new("torque", vec![30.0, 60.0, 120.0], 10.0)?.modes(), 4);
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn modes(&self) -> usize {
        self.boundaries.len() + 1
    }

    /// The range `[Z_{m−1}, Z_m]` of zone `zone` (0-based), with `−∞` as the lower end of the
    /// first zone and `+∞` as the upper end of the last.
    ///
    /// ```
    /// # use mmnarx::schedule::partition::Axis;
    /// let axis = Axis::new("torque", vec![30.0, 60.0], 10.0)?;
    /// assert_eq!(axis.zone_range(0)?, (f64::NEG_INFINITY, 30.0));
    /// assert_eq!(axis.zone_range(1)?, (30.0, 60.0));
    /// assert_eq!(axis.zone_range(2)?, (60.0, f64::INFINITY));
    /// assert!(axis.zone_range(3).is_err());
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn zone_range(&self, zone: usize) -> Result<(f64, f64), PartitionError> {
        self.check_zone(zone)?;
        Ok(zone_bounds(&self.boundaries, zone))
    }

    /// The zone (0-based) whose range `[Z_{m−1}, Z_m]` contains `x`. At a boundary `x = Z_m`, which
    /// lies in both neighbouring zones, the upper one is returned (the zone of `x` is the number
    /// of boundaries `≤ x`), so the last zone is `x ≥ Z_{Nz−1}`. `±∞` lie in
    /// the end zones; NaN is an error.
    ///
    /// ```
    /// # use mmnarx::schedule::partition::Axis;
    /// let axis = Axis::new("torque", vec![30.0, 60.0], 10.0)?;
    /// assert_eq!(axis.zone_of(29.0)?, 0);
    /// assert_eq!(axis.zone_of(30.0)?, 1); // tie: the upper zone
    /// assert_eq!(axis.zone_of(1e300)?, 2);
    /// assert!(axis.zone_of(f64::NAN).is_err());
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn zone_of(&self, x: f64) -> Result<usize, PartitionError> {
        self.check_value(x)?;
        Ok(self.zone_unchecked(x))
    }

    /// Raw salience (6) of zone `zone` (0-based) at `x`, with the corrected ramps (from 1 at the
    /// zone's edges down to 0 one buffer `Δ_Z` beyond them):
    /// 1 on `[Z_{m−1}, Z_m]`, `1 − (Z_{m−1} − x)/Δ_Z` on `[Z_{m−1} − Δ_Z, Z_{m−1}]`,
    /// `1 − (x − Z_m)/Δ_Z` on `[Z_m, Z_m + Δ_Z]`, 0 elsewhere; the first zone is open to `−∞`, the
    /// last to `+∞`.
    ///
    /// ```
    /// # use mmnarx::schedule::partition::Axis;
    /// let axis = Axis::new("torque", vec![30.0, 60.0, 120.0], 10.0)?;
    /// assert_eq!(axis.salience_of(1, 45.0)?, 1.0);
    /// assert_eq!(axis.salience_of(1, 25.0)?, 0.5); // 1 − (30 − 25)/10
    /// assert_eq!(axis.salience_of(1, 65.0)?, 0.5); // 1 − (65 − 60)/10
    /// assert_eq!(axis.salience_of(1, 75.0)?, 0.0);
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn salience_of(&self, zone: usize, x: f64) -> Result<f64, PartitionError> {
        self.check_zone(zone)?;
        self.check_value(x)?;
        Ok(self.ramp(zone, x))
    }

    /// Writes the raw saliences (6) of all `Nz` zones at `x` into `out` (see
    /// [`Axis::salience_of`]); they are not normalised. Allocation-free.
    ///
    /// ```
    /// # use mmnarx::schedule::partition::Axis;
    /// let axis = Axis::new("torque", vec![30.0, 60.0, 120.0], 10.0)?;
    /// let mut s = [0.0; 4];
    /// axis.salience(25.0, &mut s)?;
    /// assert_eq!(s, [1.0, 0.5, 0.0, 0.0]);
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn salience(&self, x: f64, out: &mut [f64]) -> Result<(), PartitionError> {
        check_len(
            "raw saliences (one per zone of the axis)",
            self.modes(),
            out.len(),
        )?;
        self.check_value(x)?;
        for (zone, o) in out.iter_mut().enumerate() {
            *o = self.ramp(zone, x);
        }
        Ok(())
    }

    /// The trapezoid (6) of a zone known to exist, at a value known not to be NaN.
    fn ramp(&self, zone: usize, x: f64) -> f64 {
        core::ramp(self, zone, x)
    }

    /// The slope `∂(6)/∂x` of the trapezoid of a zone known to exist, at a value known not to be
    /// NaN: `±1/Δ_Z` on the ramps (where the trapezoid is strictly between 0 and 1, or at 1 on
    /// the zone's side of a ramp: the one-sided slope of the branch [`Axis::ramp`] takes), 0
    /// elsewhere.
    fn ramp_slope(&self, zone: usize, x: f64) -> f64 {
        let (lo, hi) = zone_bounds(&self.boundaries, zone);
        if x < lo && 1.0 - (lo - x) / self.buffer > 0.0 {
            1.0 / self.buffer
        } else if x > hi && 1.0 - (x - hi) / self.buffer > 0.0 {
            -1.0 / self.buffer
        } else {
            0.0
        }
    }

    /// [`Axis::zone_of`] for a value known not to be NaN.
    fn zone_unchecked(&self, x: f64) -> usize {
        core::zone_of(self, x)
    }

    fn check_zone(&self, zone: usize) -> Result<(), PartitionError> {
        if zone < self.modes() {
            Ok(())
        } else {
            Err(PartitionError::ZoneOutOfRange {
                column: self.column.clone(),
                zone,
                zones: self.modes(),
            })
        }
    }

    fn check_value(&self, x: f64) -> Result<(), PartitionError> {
        if x.is_nan() {
            Err(PartitionError::NotANumber {
                column: self.column.clone(),
            })
        } else {
            Ok(())
        }
    }
}

/// Checks a slice length against the required one.
fn check_len(what: &'static str, expected: usize, found: usize) -> Result<(), PartitionError> {
    if expected == found {
        Ok(())
    } else {
        Err(PartitionError::WrongLength {
            what,
            expected,
            found,
        })
    }
}

/// The grid of one or more scheduling variables (Remark 3 of the paper): its modes are the cells,
/// `N_Σ = Π_i Nz,i` of them, and the raw salience of a cell is the product of the axes' 1-D raw
/// saliences (6).
///
/// Cells are numbered row-major with the **first axis slowest**: for zones `(z_1, …, z_r)`,
/// `mode = (…(z_1·Nz,2 + z_2)·Nz,3 + …)·Nz,r + z_r`. Deserialisation validates like
/// [`Partition::new`].
///
/// ```
/// use mmnarx::schedule::partition::{Axis, Partition};
/// let p = Partition::new(vec![
///     Axis::new("torque", vec![30.0, 60.0], 10.0)?,
///     Axis::new("speed", vec![2000.0], 100.0)?,
/// ])?;
/// assert_eq!(p.modes(), 6);
/// assert_eq!(p.mode_of(&[45.0, 2500.0])?, 3); // zones (1, 1) → 1·2 + 1
/// assert_eq!(p.describe(3)?, "torque in [30, 60], speed ≥ 2000");
/// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PartitionFile")]
pub struct Partition {
    axes: Vec<Axis>,
}

/// The unchecked shape of a [`Partition`] in a file, validated by `Partition::new` on the way in.
#[derive(Deserialize)]
struct PartitionFile {
    axes: Vec<Axis>,
}

impl TryFrom<PartitionFile> for Partition {
    type Error = PartitionError;
    fn try_from(file: PartitionFile) -> Result<Self, Self::Error> {
        Partition::new(file.axes)
    }
}

impl Partition {
    /// Builds the grid of `axes` (Remark 3): at least one axis, each scheduling variable once, and
    /// a number of cells `Π_i Nz,i` that fits a `usize`.
    ///
    /// ```
    /// use mmnarx::schedule::partition::{Axis, Partition};
    /// let a = Axis::new("torque", vec![30.0], 10.0)?;
    /// assert_eq!(Partition::new(vec![a.clone()])?.modes(), 2);
    /// assert!(Partition::new(vec![a.clone(), a]).is_err()); // same variable twice
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn new(axes: Vec<Axis>) -> Result<Self, PartitionError> {
        if axes.is_empty() {
            return Err(PartitionError::NoAxes);
        }
        for (i, axis) in axes.iter().enumerate() {
            if axes.iter().take(i).any(|a| a.column == axis.column) {
                return Err(PartitionError::DuplicateColumn {
                    column: axis.column.clone(),
                });
            }
        }
        axes.iter()
            .try_fold(1usize, |n, a| n.checked_mul(a.modes()))
            .ok_or(PartitionError::TooManyModes { axes: axes.len() })?;
        Ok(Self { axes })
    }

    /// The axes, first (slowest-varying) first.
    ///
    /// ```
    /// # use mmnarx::schedule::partition::{Axis, Partition};
    /// let p = Partition::new(vec![Axis::new("torque", vec![30.0], 10.0)?])?;
    /// assert_eq!(p.axes()[0].column(), "torque");
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn axes(&self) -> &[Axis] {
        &self.axes
    }

    /// The scheduling variables' column names, in axis order.
    ///
    /// ```
    /// # use mmnarx::schedule::partition::{Axis, Partition};
    /// let p = Partition::new(vec![
    ///     Axis::new("torque", vec![30.0], 10.0)?,
    ///     Axis::new("speed", vec![2000.0], 100.0)?,
    /// ])?;
    /// assert_eq!(p.columns().collect::<Vec<_>>(), ["torque", "speed"]);
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn columns(&self) -> impl Iterator<Item = &str> {
        self.axes.iter().map(Axis::column)
    }

    /// The number of modes `N_Σ = Π_i Nz,i` (Remark 3).
    ///
    /// ```
    /// # use mmnarx::schedule::partition::{Axis, Partition};
    /// let p = Partition::new(vec![
    ///     Axis::new("torque", vec![30.0, 60.0, 120.0], 10.0)?,
    ///     Axis::new("speed", vec![2000.0], 100.0)?,
    /// ])?;
    /// assert_eq!(p.modes(), 8);
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn modes(&self) -> usize {
        // Cannot overflow: checked in `new`.
        self.axes.iter().map(Axis::modes).product()
    }

    /// Writes the raw saliences of all cells at the scheduling values `xs` (one per axis) into
    /// `out` (one per mode): the product over the axes of the 1-D raw saliences (6) with the
    /// corrected ramps (Remark 3). Allocation-free.
    ///
    /// ```
    /// # use mmnarx::schedule::partition::{Axis, Partition};
    /// let p = Partition::new(vec![
    ///     Axis::new("torque", vec![30.0], 10.0)?,
    ///     Axis::new("speed", vec![2000.0], 100.0)?,
    /// ])?;
    /// let mut s = [0.0; 4];
    /// p.raw_salience(&[25.0, 2050.0], &mut s)?;
    /// // torque: [1, 0.5]; speed: [0.5, 1]
    /// assert_eq!(s, [0.5, 1.0, 0.25, 0.5]);
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn raw_salience(&self, xs: &[f64], out: &mut [f64]) -> Result<(), PartitionError> {
        self.check_values(xs)?;
        check_len("saliences (one per mode)", self.modes(), out.len())?;
        core::raw_salience_unchecked(&self.axes, xs, out);
        Ok(())
    }

    /// Writes the normalised saliences (7), `s̄_m = s_m / Σ_i s_i`, of all cells at the scheduling
    /// values `xs` into `out`; they sum to 1. Allocation-free.
    ///
    /// The sum never vanishes: the cell containing `xs` has raw salience exactly 1 (every factor
    /// is 1 inside its own zone, and the end zones are open to `±∞`), so the sum is at least 1 for
    /// every non-NaN input, however extreme.
    ///
    /// ```
    /// # use mmnarx::schedule::partition::{Axis, Partition};
    /// let p = Partition::new(vec![Axis::new("torque", vec![30.0, 60.0, 120.0], 10.0)?])?;
    /// let mut s = [0.0; 4];
    /// p.salience(&[25.0], &mut s)?;
    /// assert_eq!(s, [2.0 / 3.0, 1.0 / 3.0, 0.0, 0.0]);
    /// p.salience(&[-1e300], &mut s)?;
    /// assert_eq!(s, [1.0, 0.0, 0.0, 0.0]);
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn salience(&self, xs: &[f64], out: &mut [f64]) -> Result<(), PartitionError> {
        self.check_values(xs)?;
        check_len("saliences (one per mode)", self.modes(), out.len())?;
        core::normalise_unchecked(&self.axes, xs, out);
        Ok(())
    }

    /// The directional derivative `Σ_a dx_a ∂s̄_m/∂x_a` of the normalised saliences (7) at `xs`
    /// along `dxs` (one per axis), written into `out` (one per mode), exactly: with the raw
    /// saliences `s_m = Π_a r_{a,m}(x_a)` (6) and `S = Σ_m s_m`,
    /// `ds_m = Σ_a dx_a r'_{a,m}(x_a) Π_{b≠a} r_{b,m}(x_b)` and
    /// `ds̄_m = (ds_m − s̄_m dS) / S`, the ramp slopes `r'` being `±1/Δ_Z` on a ramp and 0 elsewhere
    /// (piecewise linear: at a kink, the one-sided slope of the branch the value falls in).
    /// Allocation-free.
    pub(crate) fn salience_slope(
        &self,
        xs: &[f64],
        dxs: &[f64],
        out: &mut [f64],
    ) -> Result<(), PartitionError> {
        self.check_values(xs)?;
        check_len("slopes (one per mode)", self.modes(), out.len())?;
        check_len("directions (one per axis)", self.axes.len(), dxs.len())?;
        let (mut sum, mut dsum) = (0.0, 0.0);
        for (mode, o) in out.iter_mut().enumerate() {
            let (s, ds) = self.raw_and_slope(mode, xs, dxs);
            *o = ds;
            sum += s;
            dsum += ds;
        }
        for (mode, o) in out.iter_mut().enumerate() {
            let (s, _) = self.raw_and_slope(mode, xs, dxs);
            *o = (*o - s / sum * dsum) / sum;
        }
        Ok(())
    }

    /// `(s_m, ds_m)` of [`Partition::salience_slope`] for one mode, by the product rule one axis
    /// at a time (values already checked).
    fn raw_and_slope(&self, mode: usize, xs: &[f64], dxs: &[f64]) -> (f64, f64) {
        let (mut s, mut ds) = (1.0, 0.0);
        let mut inner = self.modes();
        for ((axis, &x), &dx) in self.axes.iter().zip(xs).zip(dxs) {
            let zones = axis.modes();
            inner /= zones;
            let zone = mode / inner % zones;
            let r = axis.ramp(zone, x);
            let slope = if dx == 0.0 {
                0.0
            } else {
                dx * axis.ramp_slope(zone, x)
            };
            ds = ds * r + s * slope;
            s *= r;
        }
        (s, ds)
    }

    /// The cell (mode) containing the scheduling values `xs`: each axis's [`Axis::zone_of`]
    /// (upper zone at a boundary), combined row-major with the first axis slowest.
    ///
    /// ```
    /// # use mmnarx::schedule::partition::{Axis, Partition};
    /// let p = Partition::new(vec![
    ///     Axis::new("torque", vec![30.0, 60.0], 10.0)?,
    ///     Axis::new("speed", vec![2000.0], 100.0)?,
    /// ])?;
    /// assert_eq!(p.mode_of(&[70.0, 1000.0])?, 4); // zones (2, 0)
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn mode_of(&self, xs: &[f64]) -> Result<usize, PartitionError> {
        self.check_values(xs)?;
        Ok(self.axes.iter().zip(xs).fold(0, |mode, (axis, &x)| {
            mode * axis.modes() + axis.zone_unchecked(x)
        }))
    }

    /// The mode of the cell with the given zone on each axis (the inverse of [`Partition::cell`]).
    ///
    /// ```
    /// # use mmnarx::schedule::partition::{Axis, Partition};
    /// let p = Partition::new(vec![
    ///     Axis::new("torque", vec![30.0, 60.0], 10.0)?,
    ///     Axis::new("speed", vec![2000.0], 100.0)?,
    /// ])?;
    /// assert_eq!(p.mode_index(&[2, 1])?, 5);
    /// assert!(p.mode_index(&[3, 0]).is_err());
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn mode_index(&self, zones: &[usize]) -> Result<usize, PartitionError> {
        check_len("zone indices (one per axis)", self.axes.len(), zones.len())?;
        self.axes
            .iter()
            .zip(zones)
            .try_fold(0, |mode, (axis, &zone)| {
                axis.check_zone(zone)?;
                Ok(mode * axis.modes() + zone)
            })
    }

    /// The zone on each axis of cell `mode` (the inverse of [`Partition::mode_index`]).
    ///
    /// ```
    /// # use mmnarx::schedule::partition::{Axis, Partition};
    /// let p = Partition::new(vec![
    ///     Axis::new("torque", vec![30.0, 60.0], 10.0)?,
    ///     Axis::new("speed", vec![2000.0], 100.0)?,
    /// ])?;
    /// assert_eq!(p.cell(5)?, [2, 1]);
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn cell(&self, mode: usize) -> Result<Vec<usize>, PartitionError> {
        self.check_mode(mode)?;
        let mut inner = self.modes();
        Ok(self
            .axes
            .iter()
            .map(|axis| {
                inner /= axis.modes();
                mode / inner % axis.modes()
            })
            .collect())
    }

    /// A readable description of cell `mode`, one clause per axis: `x ≤ Z_1` for the first zone,
    /// `x in [Z_{m−1}, Z_m]` for an interior one, `x ≥ Z_{Nz−1}` for the last.
    ///
    /// ```
    /// # use mmnarx::schedule::partition::{Axis, Partition};
    /// let p = Partition::new(vec![
    ///     Axis::new("torque", vec![30.0, 60.0], 10.0)?,
    ///     Axis::new("speed", vec![2000.0], 100.0)?,
    /// ])?;
    /// assert_eq!(p.describe(0)?, "torque ≤ 30, speed ≤ 2000");
    /// assert_eq!(p.describe(3)?, "torque in [30, 60], speed ≥ 2000");
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn describe(&self, mode: usize) -> Result<String, PartitionError> {
        let cell = self.cell(mode)?;
        let clauses: Vec<String> = self
            .axes
            .iter()
            .zip(cell)
            .map(|(axis, zone)| {
                let column = &axis.column;
                match zone_bounds(&axis.boundaries, zone) {
                    (lo, hi) if lo == f64::NEG_INFINITY => format!("{column} ≤ {hi}"),
                    (lo, hi) if hi == f64::INFINITY => format!("{column} ≥ {lo}"),
                    (lo, hi) => format!("{column} in [{lo}, {hi}]"),
                }
            })
            .collect();
        Ok(clauses.join(", "))
    }

    /// Checks a mode index.
    fn check_mode(&self, mode: usize) -> Result<(), PartitionError> {
        if mode < self.modes() {
            Ok(())
        } else {
            Err(PartitionError::ModeOutOfRange {
                mode,
                modes: self.modes(),
            })
        }
    }

    /// Checks one scheduling value per axis, none NaN.
    pub(crate) fn check_values(&self, xs: &[f64]) -> Result<(), PartitionError> {
        check_len("schedule values (one per axis)", self.axes.len(), xs.len())?;
        self.axes
            .iter()
            .zip(xs)
            .try_for_each(|(axis, &x)| axis.check_value(x))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    /// Z = [30, 60, 120], Δ = 10: zones (−∞, 30], [30, 60], [60, 120], [120, ∞).
    fn torque() -> Axis {
        Axis::new("torque", vec![30.0, 60.0, 120.0], 10.0).unwrap()
    }

    #[test]
    fn raw_and_normalised_saliences_by_hand() {
        // (x, raw, normalised), computed by hand from (6) with the corrected ramps and (7).
        // e.g. x = 28: zone 1 ramp 1 − (30 − 28)/10 = 0.8, sum 1.8 → [1/1.8, 0.8/1.8] = [5/9, 4/9].
        let cases: [(f64, [f64; 4], [f64; 4]); 15] = [
            (20.0, [1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]),
            (25.0, [1.0, 0.5, 0.0, 0.0], [2.0 / 3.0, 1.0 / 3.0, 0.0, 0.0]),
            (28.0, [1.0, 0.8, 0.0, 0.0], [5.0 / 9.0, 4.0 / 9.0, 0.0, 0.0]),
            (30.0, [1.0, 1.0, 0.0, 0.0], [0.5, 0.5, 0.0, 0.0]),
            (35.0, [0.5, 1.0, 0.0, 0.0], [1.0 / 3.0, 2.0 / 3.0, 0.0, 0.0]),
            (40.0, [0.0, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]),
            (45.0, [0.0, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]),
            (55.0, [0.0, 1.0, 0.5, 0.0], [0.0, 2.0 / 3.0, 1.0 / 3.0, 0.0]),
            (60.0, [0.0, 1.0, 1.0, 0.0], [0.0, 0.5, 0.5, 0.0]),
            (62.0, [0.0, 0.8, 1.0, 0.0], [0.0, 4.0 / 9.0, 5.0 / 9.0, 0.0]),
            (65.0, [0.0, 0.5, 1.0, 0.0], [0.0, 1.0 / 3.0, 2.0 / 3.0, 0.0]),
            (
                115.0,
                [0.0, 0.0, 1.0, 0.5],
                [0.0, 0.0, 2.0 / 3.0, 1.0 / 3.0],
            ),
            (120.0, [0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 0.5, 0.5]),
            (
                125.0,
                [0.0, 0.0, 0.5, 1.0],
                [0.0, 0.0, 1.0 / 3.0, 2.0 / 3.0],
            ),
            (130.0, [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]),
        ];
        let axis = torque();
        let p = Partition::new(vec![axis.clone()]).unwrap();
        let mut raw = [0.0; 4];
        let mut norm = [0.0; 4];
        for (x, want_raw, want_norm) in cases {
            axis.salience(x, &mut raw).unwrap();
            p.salience(&[x], &mut norm).unwrap();
            for m in 0..4 {
                assert_relative_eq!(raw[m], want_raw[m], epsilon = 1e-12);
                assert_relative_eq!(norm[m], want_norm[m], epsilon = 1e-12);
                assert_relative_eq!(
                    axis.salience_of(m, x).unwrap(),
                    want_raw[m],
                    epsilon = 1e-12
                );
            }
        }
    }

    #[test]
    fn salience_slopes_are_the_derivatives_of_the_normalised_saliences() {
        let p = Partition::new(vec![
            torque(),
            Axis::new("speed", vec![1000.0, 2000.0], 100.0).unwrap(),
        ])
        .unwrap();
        let (mut slope, mut up, mut down) = ([0.0; 12], [0.0; 12], [0.0; 12]);
        // on ramps of both axes, inside zones, and between the ramps of two zones
        for xs in [
            [25.0, 1050.0],
            [45.0, 1500.0],
            [118.0, 1960.0],
            [65.0, 930.0],
        ] {
            for dxs in [[1.0, 0.0], [0.0, 1.0], [1.0, 2.0]] {
                p.salience_slope(&xs, &dxs, &mut slope).unwrap();
                let h = 1e-6;
                let at = |t: f64| [xs[0] + t * dxs[0], xs[1] + t * dxs[1]];
                p.salience(&at(h), &mut up).unwrap();
                p.salience(&at(-h), &mut down).unwrap();
                for m in 0..12 {
                    assert_relative_eq!(slope[m], (up[m] - down[m]) / (2.0 * h), epsilon = 1e-8);
                }
                assert!(slope.iter().sum::<f64>().abs() < 1e-15);
            }
        }
        assert!(
            p.salience_slope(&[f64::NAN, 0.0], &[1.0, 0.0], &mut slope)
                .is_err()
        );
        assert!(p.salience_slope(&[0.0, 0.0], &[1.0], &mut slope).is_err());
    }

    #[test]
    fn extreme_schedule_values_still_normalise() {
        let p = Partition::new(vec![
            torque(),
            Axis::new("speed", vec![1000.0, 2000.0], 100.0).unwrap(),
        ])
        .unwrap();
        let mut s = [0.0; 12];
        for xs in [
            [1e300, -1e300],
            [-1e300, 1e300],
            [f64::INFINITY, f64::NEG_INFINITY],
            [f64::MAX, f64::MIN],
        ] {
            p.salience(&xs, &mut s).unwrap();
            assert_eq!(s.iter().sum::<f64>(), 1.0);
            assert_eq!(s[p.mode_of(&xs).unwrap()], 1.0);
        }
    }

    #[test]
    fn zone_of_and_ranges() {
        let axis = torque();
        assert_eq!(axis.zone_of(f64::NEG_INFINITY).unwrap(), 0);
        assert_eq!(axis.zone_of(29.999).unwrap(), 0);
        assert_eq!(axis.zone_of(30.0).unwrap(), 1);
        assert_eq!(axis.zone_of(60.0).unwrap(), 2);
        assert_eq!(axis.zone_of(119.0).unwrap(), 2);
        assert_eq!(axis.zone_of(120.0).unwrap(), 3);
        assert_eq!(axis.zone_range(3).unwrap(), (120.0, f64::INFINITY));
        assert_eq!(
            axis.zone_range(4).unwrap_err().to_string(),
            "zone 5 of 'torque' does not exist: it has 4 zones, numbered from 1"
        );
        assert_eq!(
            axis.zone_of(f64::NAN).unwrap_err().to_string(),
            "the value of scheduling variable 'torque' is NaN"
        );
        assert!(axis.salience_of(4, 0.0).is_err());
        assert!(axis.salience(0.0, &mut [0.0; 3]).is_err());
    }

    #[test]
    fn invalid_axes_give_readable_errors() {
        let msg = |z: Vec<f64>, d: f64| Axis::new("torque", z, d).unwrap_err().to_string();
        assert_eq!(
            msg(vec![30.0, 60.0, 50.0], 5.0),
            "boundaries of 'torque' must increase: Z_3 = 50 comes after Z_2 = 60"
        );
        assert_eq!(
            msg(vec![30.0, 60.0, 60.0], 5.0),
            "boundary 60 of 'torque' is given twice (Z_2 and Z_3)"
        );
        assert_eq!(
            msg(vec![30.0, 50.0, 60.0], 12.0),
            "buffer 12 of 'torque' is not below the narrowest zone width 10 (zone [50, 60])"
        );
        assert_eq!(
            msg(vec![30.0, 50.0, 60.0], 10.0),
            "buffer 10 of 'torque' is not below the narrowest zone width 10 (zone [50, 60])"
        );
        assert_eq!(
            msg(vec![30.0, f64::NAN], 5.0),
            "boundary Z_2 of 'torque' is NaN: boundaries must be finite numbers"
        );
        assert_eq!(
            msg(vec![f64::INFINITY], 5.0),
            "boundary Z_1 of 'torque' is inf: boundaries must be finite numbers"
        );
        assert_eq!(
            msg(vec![30.0], f64::NAN),
            "buffer NaN of 'torque' must be a positive finite number"
        );
        assert_eq!(
            msg(vec![30.0], 0.0),
            "buffer 0 of 'torque' must be a positive finite number"
        );
        assert_eq!(
            msg(vec![], 5.0),
            "axis 'torque' has no boundaries: give at least one to split it into two modes"
        );
        // One boundary: no interior zone, any positive buffer is valid.
        assert!(Axis::new("torque", vec![30.0], 1e6).is_ok());
    }

    #[test]
    fn invalid_partitions_and_inputs() {
        assert_eq!(Partition::new(vec![]).unwrap_err(), PartitionError::NoAxes);
        assert_eq!(
            Partition::new(vec![torque(), torque()])
                .unwrap_err()
                .to_string(),
            "scheduling variable 'torque' appears on two axes of the partition"
        );
        let wide: Vec<Axis> = (0..70)
            .map(|i| Axis::new(format!("x{i}"), vec![0.0, 1.0], 0.5).unwrap())
            .collect();
        assert_eq!(
            Partition::new(wide).unwrap_err(),
            PartitionError::TooManyModes { axes: 70 }
        );
        let p = Partition::new(vec![torque()]).unwrap();
        assert_eq!(
            p.salience(&[1.0, 2.0], &mut [0.0; 4])
                .unwrap_err()
                .to_string(),
            "expected 1 schedule values (one per axis), got 2"
        );
        assert_eq!(
            p.salience(&[1.0], &mut [0.0; 3]).unwrap_err().to_string(),
            "expected 4 saliences (one per mode), got 3"
        );
        assert!(p.mode_of(&[f64::NAN]).is_err());
        assert!(p.mode_index(&[0, 0]).is_err());
        assert_eq!(
            p.describe(4).unwrap_err().to_string(),
            "mode 5 does not exist: there are 4 modes, numbered from 1"
        );
    }

    #[test]
    fn cells_modes_and_descriptions_agree() {
        let p = Partition::new(vec![
            torque(),
            Axis::new("speed", vec![2000.0], 100.0).unwrap(),
        ])
        .unwrap();
        for mode in 0..p.modes() {
            let cell = p.cell(mode).unwrap();
            assert_eq!(cell, [mode / 2, mode % 2]);
            assert_eq!(p.mode_index(&cell).unwrap(), mode);
        }
        assert_eq!(p.mode_of(&[130.0, 1999.0]).unwrap(), 6);
        assert_eq!(p.describe(6).unwrap(), "torque ≥ 120, speed ≤ 2000");
        assert_eq!(p.describe(5).unwrap(), "torque in [60, 120], speed ≥ 2000");
    }

    #[test]
    fn serde_round_trip_and_corrupt_files() {
        let p = Partition::new(vec![
            torque(),
            Axis::new("speed", vec![2000.0], 100.0).unwrap(),
        ])
        .unwrap();
        let json = serde_json::to_string(&p).unwrap();
        assert_eq!(serde_json::from_str::<Partition>(&json).unwrap(), p);
        let bad_buffer = r#"{"axes":[{"column":"t","boundaries":[30,50,60],"buffer":12}]}"#;
        let err = serde_json::from_str::<Partition>(bad_buffer).unwrap_err();
        assert!(err.to_string().contains("narrowest zone width 10"), "{err}");
        let twice = r#"{"axes":[{"column":"t","boundaries":[1],"buffer":1},
                                {"column":"t","boundaries":[2],"buffer":1}]}"#;
        assert!(serde_json::from_str::<Partition>(twice).is_err());
    }

    #[test]
    fn default_buffer_rules() {
        // A quarter of the narrowest interior zone [50, 60].
        assert_eq!(default_buffer(&[30.0, 50.0, 60.0], 0.0, 100.0), 2.5);
        // Paper's Table 2 boundaries: narrowest zone 30.
        assert_eq!(
            default_buffer(&[30.0, 60.0, 120.0, 150.0, 180.0], 0.0, 1.0),
            7.5
        );
        // Zones wider than f64::MAX still give a finite buffer.
        let huge = [-1e308, 1e308];
        assert!(Axis::new("x", huge.to_vec(), default_buffer(&huge, 0.0, 1.0)).is_ok());
        // One boundary: a tenth of the data range, else of max(|Z_1|, 1).
        assert_eq!(default_buffer(&[5.0], 0.0, 10.0), 1.0);
        assert_eq!(default_buffer(&[-50.0], 3.0, 3.0), 5.0);
        assert_eq!(default_buffer(&[0.2], f64::NAN, 1.0), 0.1);
        assert_eq!(default_buffer(&[0.2], -f64::MAX, f64::MAX), 0.1);
    }

    /// Strictly increasing boundaries from a start and positive gaps.
    fn boundaries(max: usize) -> impl Strategy<Value = Vec<f64>> {
        (-1e3..1e3f64, prop::collection::vec(0.1..100.0f64, 0..max)).prop_map(|(start, gaps)| {
            let mut z = vec![start];
            for g in gaps {
                z.push(z.last().unwrap() + g);
            }
            z
        })
    }

    /// A valid axis with a buffer anywhere in (0, narrowest width).
    fn axis(name: &'static str) -> impl Strategy<Value = Axis> {
        (boundaries(5), 0.01..0.99f64).prop_map(move |(z, f)| {
            let width = narrowest_zone(&z).map_or(50.0, |(lo, hi)| hi - lo);
            Axis::new(name, z, f * width).unwrap()
        })
    }

    proptest! {
        #[test]
        fn default_buffer_is_always_valid(z in boundaries(6), lo in -1e6..1e6f64, span in -10.0..1e6f64) {
            let d = default_buffer(&z, lo, lo + span);
            prop_assert!(Axis::new("x", z, d).is_ok());
        }

        #[test]
        fn weights_in_unit_interval_and_sum_to_one(a in axis("t"), x in -2e3..2e3f64) {
            let p = Partition::new(vec![a]).unwrap();
            let mut s = vec![0.0; p.modes()];
            p.salience(&[x], &mut s).unwrap();
            prop_assert!(s.iter().all(|&w| (0.0..=1.0).contains(&w)));
            prop_assert!((s.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            let mut raw = vec![0.0; p.modes()];
            p.raw_salience(&[x], &mut raw).unwrap();
            prop_assert!(raw.iter().all(|&w| (0.0..=1.0).contains(&w)));
        }

        #[test]
        fn normalised_weights_are_lipschitz(a in axis("t"), x in -2e3..2e3f64, dx in -5.0..5.0f64) {
            let buffer = a.buffer();
            let p = Partition::new(vec![a]).unwrap();
            let mut s1 = vec![0.0; p.modes()];
            let mut s2 = vec![0.0; p.modes()];
            p.salience(&[x], &mut s1).unwrap();
            p.salience(&[x + dx], &mut s2).unwrap();
            for (w1, w2) in s1.iter().zip(&s2) {
                prop_assert!((w1 - w2).abs() <= dx.abs() / buffer + 1e-9);
            }
        }

        #[test]
        fn grid_is_product_of_axes(a in axis("t"), b in axis("n"), x in -2e3..2e3f64, y in -2e3..2e3f64) {
            let (sa, sb) = (a.modes(), b.modes());
            let mut ra = vec![0.0; sa];
            let mut rb = vec![0.0; sb];
            a.salience(x, &mut ra).unwrap();
            b.salience(y, &mut rb).unwrap();
            let p = Partition::new(vec![a, b]).unwrap();
            let mut raw = vec![0.0; p.modes()];
            p.raw_salience(&[x, y], &mut raw).unwrap();
            for i in 0..sa {
                for j in 0..sb {
                    prop_assert_eq!(raw[i * sb + j], ra[i] * rb[j]);
                }
            }
            let mut s = vec![0.0; p.modes()];
            p.salience(&[x, y], &mut s).unwrap();
            prop_assert!((s.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            prop_assert_eq!(raw[p.mode_of(&[x, y]).unwrap()], 1.0);
        }
    }
}
