//! The loop's model made runnable in the quarter car. The rig imposed the motion, so the data
//! cannot say whether an input that remembers the solved acceleration (a lagged or delayed l̈,
//! the jerk) closes a stable loop in the car. Where the car refuses a selection through such
//! inputs, two car-runnable answers are scored on the training part: that selection refitted
//! without them ([`LoopOutcome::fall_back_for_car`]), and the loop run again without offering
//! them, which may choose other inputs in their place (a velocity lag for a compliance). The
//! lower blocked-CV error decides; the test part only reports.

use super::final_stage::Prepare;
use super::outcome::{LoopOutcome, Reselection};
use super::{loop_data, run_with_window, LoopData, LoopError, LoopOptions, Records};
use crate::coupling::feeds_acceleration_back;
use crate::pipeline::Prepared;

/// The loop's data on the records the final model was fitted on: refitted at another window,
/// or the loop's.
fn data_of<'a>(data: &'a Prepared, validate: Option<&'a Prepared>, refit: &'a Option<Records>, opts: &LoopOptions) -> LoopData<'a> {
    match refit {
        Some((p, v)) => loop_data(p, v.as_ref(), opts),
        None => loop_data(data, validate, opts),
    }
}

/// The window's records for one more run of the loop.
fn again<'a, E>(w: &'a mut Option<(f64, Prepare<'_, E>)>) -> Option<(f64, Prepare<'a, E>)> {
    w.as_mut().map(|(ms, p)| (*ms, &mut **p as Prepare<'a, E>))
}

/// Runs the loop ([`run_with_window`]) and settles its model for the car: as it is where the car
/// runs it, else as the module's doc says. Returns the outcome and, as [`run_with_window`]
/// does, the records its final model was fitted on when another window won.
pub fn run_for_car<E: From<LoopError>>(
    data: &Prepared,
    validate: Option<&Prepared>,
    opts: &LoopOptions,
    mut window: Option<(f64, Prepare<E>)>,
    err: impl Fn(String) -> E,
) -> Result<(LoopOutcome, Option<Records>), E> {
    let (mut o, refit) = run_with_window(data, validate, opts, again(&mut window))?;
    let d = data_of(data, validate, &refit, opts);
    let feeds_back = o.final_trained().features.iter().any(feeds_acceleration_back);
    let first_drive = if feeds_back && !opts.car_closable { o.drive_in_car().map_err(&err)? } else { "runs".into() };
    if first_drive == "runs" {
        o.fall_back_for_car(&d).map_err(&err)?;
        return Ok((o, refit));
    }
    let first = (o.effect_names(), o.final_model.clone(), o.seconds.total);
    o.fall_back_for_car(&d).map_err(&err)?;
    let fb = o.car_fallback.clone().expect("the car refused the model");
    let refit_cv = if fb.kept { Some(o.final_cv(&d, opts).map_err(&err)?) } else { None };
    let closable = LoopOptions { car_closable: true, ..opts.clone() };
    let (mut o2, refit2) = run_with_window(data, validate, &closable, again(&mut window))?;
    let d2 = data_of(data, validate, &refit2, opts);
    let mut drive = o2.drive_in_car().map_err(&err)?;
    let mut cv = o2.final_stage_cv();
    // without those inputs the car may still refuse a steep ∂F/∂a: the same stages, and the
    // refit's own CV
    if drive != "runs" && o2.fall_back_for_car(&d2).map_err(&err)?.is_some_and(|fb| fb.kept) {
        drive = "runs".into();
        cv = o2.final_cv(&d2, opts).map_err(&err)?;
    }
    let kept = drive == "runs" && refit_cv.is_none_or(|r| cv <= r);
    let r = Reselection {
        first_effects: first.0,
        first_inputs: first.1.inputs,
        first_drive,
        first_nrmse_test: first.1.nrmse_test,
        refit_inputs: if fb.kept { o.final_model.inputs.clone() } else { Vec::new() },
        refit_nrmse_cv: refit_cv,
        refit_nrmse_test: fb.kept.then_some(fb.nrmse_test_after),
        effects: o2.effect_names(),
        nrmse_cv: cv,
        nrmse_test: o2.final_model.nrmse_test,
        drive,
        kept,
        seconds_first: first.2,
    };
    if kept {
        o2.reselection = Some(r);
        Ok((o2, refit2))
    } else {
        o.reselection = Some(r);
        Ok((o, refit))
    }
}
