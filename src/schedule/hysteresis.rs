//! Hierarchical (hard) switching, the baseline of the paper's Table 2: one local
//! model at a time, the one whose zone holds the schedule, with a hysteresis band per axis so the
//! choice does not chatter when the schedule dithers on a boundary.

use super::partition::{Partition, PartitionError};
use mmnarx_core::schedule as core;

/// The current cell of a hard switch and its hysteresis bands.
///
/// Rule, per axis: the current zone `[Z_{m−1}, Z_m]` is kept while `x` stays within
/// `[Z_{m−1} − b, Z_m + b]` (the zone widened by the band `b` on each side); otherwise the switch
/// jumps to the zone containing `x` ([`Axis::zone_of`](super::partition::Axis::zone_of), the upper
/// zone at a boundary). On the first call, and after [`HierarchicalSwitch::reset`], it takes the
/// zone containing `x`. With the default band `Δ_Z`, the switch happens where the neighbour's
/// trapezoid (6) is about to reach full salience on the far side of the band.
///
/// ```
/// use mmnarx::schedule::hysteresis::HierarchicalSwitch;
/// use mmnarx::schedule::partition::{Axis, Partition};
/// let p = Partition::new(vec![Axis::new("torque", vec![30.0, 60.0], 10.0)?])?;
/// let mut switch = HierarchicalSwitch::new(&p);
/// let mut w = [0.0; 3];
/// assert_eq!(switch.select(&p, &[55.0], &mut w)?, 1);
/// assert_eq!(switch.select(&p, &[65.0], &mut w)?, 1); // within the band: kept
/// assert_eq!(switch.select(&p, &[71.0], &mut w)?, 2); // beyond it: switched
/// assert_eq!(w, [0.0, 0.0, 1.0]);
/// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct HierarchicalSwitch {
    bands: Vec<f64>,
    current: Vec<usize>,
    started: bool,
}

impl HierarchicalSwitch {
    /// A switch for `partition` whose band on each axis is that axis's buffer `Δ_Z`.
    ///
    /// ```
    /// # use mmnarx::schedule::hysteresis::HierarchicalSwitch;
    /// # use mmnarx::schedule::partition::{Axis, Partition};
    /// let p = Partition::new(vec![Axis::new("torque", vec![30.0], 10.0)?])?;
    /// assert_eq!(HierarchicalSwitch::new(&p).bands(), &[10.0]);
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn new(partition: &Partition) -> Self {
        Self {
            bands: partition.axes().iter().map(|a| a.buffer()).collect(),
            current: vec![0; partition.axes().len()],
            started: false,
        }
    }

    /// A switch for `partition` with the given bands (one per axis, each finite and `≥ 0`; 0 means
    /// no hysteresis).
    ///
    /// ```
    /// # use mmnarx::schedule::hysteresis::HierarchicalSwitch;
    /// # use mmnarx::schedule::partition::{Axis, Partition};
    /// let p = Partition::new(vec![Axis::new("torque", vec![30.0], 10.0)?])?;
    /// assert!(HierarchicalSwitch::with_bands(&p, &[0.0]).is_ok());
    /// assert!(HierarchicalSwitch::with_bands(&p, &[-1.0]).is_err());
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn with_bands(partition: &Partition, bands: &[f64]) -> Result<Self, PartitionError> {
        let axes = partition.axes();
        if axes.len() != bands.len() {
            return Err(PartitionError::WrongLength {
                what: "hysteresis bands (one per axis)",
                expected: axes.len(),
                found: bands.len(),
            });
        }
        if let Some((axis, &band)) = axes
            .iter()
            .zip(bands)
            .find(|(_, b)| !(b.is_finite() && **b >= 0.0))
        {
            return Err(PartitionError::InvalidBand {
                column: axis.column().to_owned(),
                band,
            });
        }
        Ok(Self {
            bands: bands.to_vec(),
            ..Self::new(partition)
        })
    }

    /// The hysteresis band of each axis.
    ///
    /// ```
    /// # use mmnarx::schedule::hysteresis::HierarchicalSwitch;
    /// # use mmnarx::schedule::partition::{Axis, Partition};
    /// let p = Partition::new(vec![Axis::new("torque", vec![30.0], 10.0)?])?;
    /// assert_eq!(HierarchicalSwitch::with_bands(&p, &[2.5])?.bands(), &[2.5]);
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn bands(&self) -> &[f64] {
        &self.bands
    }

    /// Forgets the current cell: the next [`HierarchicalSwitch::select`] takes the cell containing
    /// its schedule values.
    ///
    /// ```
    /// # use mmnarx::schedule::hysteresis::HierarchicalSwitch;
    /// # use mmnarx::schedule::partition::{Axis, Partition};
    /// let p = Partition::new(vec![Axis::new("torque", vec![30.0], 10.0)?])?;
    /// let mut switch = HierarchicalSwitch::new(&p);
    /// let mut w = [0.0; 2];
    /// assert_eq!(switch.select(&p, &[25.0], &mut w)?, 0);
    /// assert_eq!(switch.select(&p, &[35.0], &mut w)?, 0); // kept by the band
    /// switch.reset();
    /// assert_eq!(switch.select(&p, &[35.0], &mut w)?, 1);
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn reset(&mut self) {
        self.started = false;
    }

    /// Applies the switching rule to the schedule values `xs` (one per axis of `partition`, the
    /// partition this switch was made for), writes the one-hot weights of the selected mode into
    /// `out` (one per mode) and returns that mode. Allocation-free. On an error the state is
    /// unchanged.
    ///
    /// ```
    /// # use mmnarx::schedule::hysteresis::HierarchicalSwitch;
    /// # use mmnarx::schedule::partition::{Axis, Partition};
    /// let p = Partition::new(vec![Axis::new("torque", vec![30.0, 60.0], 10.0)?])?;
    /// let mut switch = HierarchicalSwitch::new(&p);
    /// let mut w = [0.0; 3];
    /// assert_eq!(switch.select(&p, &[500.0], &mut w)?, 2);
    /// assert_eq!(w, [0.0, 0.0, 1.0]);
    /// # Ok::<(), mmnarx::schedule::partition::PartitionError>(())
    /// ```
    pub fn select(
        &mut self,
        partition: &Partition,
        xs: &[f64],
        out: &mut [f64],
    ) -> Result<usize, PartitionError> {
        if self.bands.len() != partition.axes().len() {
            return Err(PartitionError::WrongLength {
                what: "axes in the partition this switch was made for",
                expected: self.bands.len(),
                found: partition.axes().len(),
            });
        }
        // Validates `xs` (one per axis, none NaN) before any state changes.
        partition.mode_of(xs)?;
        if out.len() != partition.modes() {
            return Err(PartitionError::WrongLength {
                what: "weights (one per mode)",
                expected: partition.modes(),
                found: out.len(),
            });
        }
        core::switch(
            partition.axes(),
            &self.bands,
            &mut self.current,
            &mut self.started,
            xs,
            out,
        )
        .ok_or(PartitionError::WrongLength {
            what: "zones (one per axis)",
            expected: partition.axes().len(),
            found: self.current.len(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schedule::partition::Axis;

    fn torque() -> Partition {
        Partition::new(vec![
            Axis::new("torque", vec![30.0, 60.0, 120.0], 10.0).unwrap(),
        ])
        .unwrap()
    }

    /// The modes selected along a schedule.
    fn run(switch: &mut HierarchicalSwitch, p: &Partition, schedule: &[&[f64]]) -> Vec<usize> {
        let mut w = vec![0.0; p.modes()];
        schedule
            .iter()
            .map(|xs| {
                let mode = switch.select(p, xs, &mut w).unwrap();
                assert_eq!(w.iter().sum::<f64>(), 1.0);
                assert_eq!(w[mode], 1.0);
                mode
            })
            .collect()
    }

    #[test]
    fn dithering_within_the_band_does_not_switch() {
        let p = torque();
        let mut s = HierarchicalSwitch::new(&p);
        // Zone 1 is [30, 60], widened to [20, 70] by the band 10.
        let xs: &[&[f64]] = &[
            &[58.0],
            &[62.0],
            &[59.0],
            &[69.9],
            &[55.0],
            &[70.0],
            &[61.0],
        ];
        assert_eq!(run(&mut s, &p, xs), [1; 7]);
    }

    #[test]
    fn crossing_beyond_the_band_switches_once() {
        let p = torque();
        let mut s = HierarchicalSwitch::new(&p);
        // Beyond 70 it switches to zone 2 = [60, 120], widened to [50, 130]: 55 keeps it.
        let xs: &[&[f64]] = &[
            &[58.0],
            &[65.0],
            &[70.5],
            &[62.0],
            &[55.0],
            &[50.0],
            &[49.0],
        ];
        assert_eq!(run(&mut s, &p, xs), [1, 1, 2, 2, 2, 2, 1]);
    }

    #[test]
    fn large_jumps_land_in_the_right_zone() {
        let p = torque();
        let mut s = HierarchicalSwitch::new(&p);
        let xs: &[&[f64]] = &[&[0.0], &[500.0], &[-1e300], &[90.0], &[1e300], &[45.0]];
        assert_eq!(run(&mut s, &p, xs), [0, 3, 0, 2, 3, 1]);
    }

    #[test]
    fn zero_band_switches_at_the_boundary() {
        let p = torque();
        let mut s = HierarchicalSwitch::with_bands(&p, &[0.0]).unwrap();
        let xs: &[&[f64]] = &[&[59.0], &[60.0], &[60.5], &[59.9]];
        // At 60 zone 1 still holds x (closed zones); 60.5 leaves it; 59.9 leaves [60, 120].
        assert_eq!(run(&mut s, &p, xs), [1, 1, 2, 1]);
    }

    #[test]
    fn two_axes_switch_independently() {
        let p = Partition::new(vec![
            Axis::new("torque", vec![30.0, 60.0], 10.0).unwrap(),
            Axis::new("speed", vec![2000.0], 100.0).unwrap(),
        ])
        .unwrap();
        let mut s = HierarchicalSwitch::new(&p);
        let xs: &[&[f64]] = &[
            &[25.0, 1950.0], // zones (0, 0)
            &[35.0, 2050.0], // both within their bands: (0, 0)
            &[45.0, 2050.0], // torque beyond 40: (1, 0)
            &[45.0, 2101.0], // speed beyond 2100: (1, 1)
            &[25.0, 1950.0], // 25 in [20, 70] and 1950 in [1900, ∞): kept, (1, 1)
            &[19.0, 1899.0], // both leave: (0, 0)
        ];
        assert_eq!(run(&mut s, &p, xs), [0, 0, 2, 3, 3, 0]);
    }

    #[test]
    fn errors_leave_the_state_alone() {
        let p = torque();
        let mut s = HierarchicalSwitch::new(&p);
        let mut w = [0.0; 4];
        assert_eq!(s.select(&p, &[58.0], &mut w).unwrap(), 1);
        assert!(s.select(&p, &[f64::NAN], &mut w).is_err());
        assert!(s.select(&p, &[58.0, 1.0], &mut w).is_err());
        assert!(s.select(&p, &[100.0], &mut [0.0; 3]).is_err());
        assert_eq!(s.select(&p, &[65.0], &mut w).unwrap(), 1);
        let other = Partition::new(vec![
            Axis::new("a", vec![1.0], 0.5).unwrap(),
            Axis::new("b", vec![1.0], 0.5).unwrap(),
        ])
        .unwrap();
        assert_eq!(
            s.select(&other, &[0.0, 0.0], &mut w)
                .unwrap_err()
                .to_string(),
            "expected 1 axes in the partition this switch was made for, got 2"
        );
        assert_eq!(
            HierarchicalSwitch::with_bands(&p, &[f64::NAN])
                .unwrap_err()
                .to_string(),
            "hysteresis band NaN of 'torque' must be a finite number ≥ 0"
        );
        assert!(HierarchicalSwitch::with_bands(&p, &[1.0, 1.0]).is_err());
    }
}
