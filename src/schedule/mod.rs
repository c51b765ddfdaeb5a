//! The schedule stage: which local model speaks when, (6)–(9) of the paper.
//!
//! * [`partition`]: boundaries and buffers of the scheduling (characteristic) variables, the
//!   trapezoidal salience (6) with corrected ramps, its normalisation (7),
//!   and grids of several variables (Remark 3);
//! * [`auto`]: boundaries chosen by clustering the scheduling variable (the paper's future work);
//! * [`split`]: boundaries placed one by one where they lower the fitted model's training
//!   free-run error most, as local model trees place theirs;
//! * [`hysteresis`]: hierarchical (hard) switching with a hysteresis band, the paper's baseline;
//! * [`reweight`]: the online re-weighting (8) by recent one-step prediction errors, renormalised
//!   to sum 1, ready for the mixed output (9);
//! * [`mixing`]: [`mixing::MultiModel`], the local models mixed by the schedule (9), with (8) and
//!   hierarchical switching;
//! * [`spec`]: the multiple-model settings, their errors and results, and the partition and mode
//!   weights they resolve to;
//! * [`local_fit`]: the multiple-model fit ([`local_fit::fit_multi`]): split axes placed, then one
//!   weighted structure search per mode, all modes' Gram matrices in one pass;
//! * [`refine`]: the parameters of all modes re-estimated on the mixed model's free-run error
//!   (output-error Levenberg–Marquardt from the least-squares start);
//! * [`output_error`]: modes fitted on the mixed free-run error as shrunk deviations from one
//!   global model;
//! * [`select`]: settings scored on the training record by rolling-origin free-run validation or
//!   blocked cross-validation of the free run.
//!
//! Zones and modes are indexed from 0: the paper's mode `m` is index `m − 1`; messages number
//! them from 1, as the paper and the fit summary do.

pub mod auto;
pub mod hysteresis;
pub mod local_fit;
pub mod mixing;
pub mod output_error;
pub mod partition;
pub mod refine;
pub mod reweight;
pub mod select;
pub mod spec;
pub mod split;
