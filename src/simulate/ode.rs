//! Dormand–Prince 5(4) explicit Runge–Kutta integrator with adaptive step
//! size, continuous (dense) output and event location.
//!
//! The method is the one of Hairer, Nørsett & Wanner, *Solving Ordinary
//! Differential Equations I* (2nd ed.), section II.4 (embedded pair of
//! Dormand & Prince, Table 5.2, with the "first same as last" property),
//! section II.4 (automatic step size control, starting step size) and
//! section II.6 (the dense output of order 4 of DOPRI5, and the location of
//! events as roots of an event function evaluated on the dense output).
//!
//! The step is accepted when the scaled error estimate
//! `err = sqrt(1/n · Σ (e_i / sc_i)²)`, `sc_i = atol + rtol·max(|y_i|, |ŷ_i|)`,
//! is at most 1; the new step is `h·min(facmax, max(facmin, 0.9·err^(−1/5)))`.
//!
//! Events: after every accepted step each event function `g(t, y)` is
//! evaluated at the end of the step; when it changed sign in the requested
//! direction, the crossing is bracketed in `[t_n, t_n + h]` and located with
//! the Anderson–Björck variant of regula falsi on `g(t, y_dense(t))` until the
//! bracket is shorter than the event tolerance. The integration then stops at
//! the right end of the bracket (where the event function has crossed), so
//! that the caller can switch the right-hand side and restart.

use std::fmt;

/// Dormand–Prince coefficients (HNW I, Table II.5.2).
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
/// Error coefficients e_i = b_i − b̂_i.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
/// Dense output coefficients of DOPRI5 (HNW I, section II.6, as in the
/// authors' code `dopri5`).
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// Step size control parameters (HNW I, II.4).
const SAFETY: f64 = 0.9;
const FAC_MIN: f64 = 0.2;
const FAC_MAX: f64 = 10.0;

/// Tolerances and limits of one integration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance (dimensionless).
    pub rtol: f64,
    /// Absolute tolerance, applied to every component in its own unit.
    pub atol: f64,
    /// Largest step allowed, in the unit of the independent variable.
    pub h_max: f64,
    /// Events are located to a bracket shorter than this (unit of t).
    pub event_tol: f64,
    /// Maximum number of attempted steps before giving up.
    pub max_steps: usize,
    /// First step to try (e.g. [`Stop::h_next`] of a previous segment);
    /// `None`: chosen by the HNW starting-step algorithm.
    pub first_step: Option<f64>,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            rtol: 1e-8,
            atol: 1e-10,
            h_max: f64::INFINITY,
            event_tol: 1e-12,
            max_steps: 1_000_000,
            first_step: None,
        }
    }
}

/// In which direction an event function must cross zero to trigger.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// From negative to non-negative.
    Rising,
    /// From positive to non-positive.
    Falling,
    /// Either way.
    Either,
}

/// A boxed event function `g(t, y)`.
pub type EventFn<'a> = Box<dyn Fn(f64, &[f64]) -> f64 + 'a>;

/// An event: a scalar function of `(t, y)` whose zero crossing stops the
/// integration.
pub struct Event<'a> {
    /// The event function.
    pub g: EventFn<'a>,
    /// Which crossings count.
    pub direction: Direction,
}

impl<'a> Event<'a> {
    /// A new event.
    pub fn new(direction: Direction, g: impl Fn(f64, &[f64]) -> f64 + 'a) -> Self {
        Event {
            g: Box::new(g),
            direction,
        }
    }

    fn crossed(&self, g0: f64, g1: f64) -> bool {
        match self.direction {
            Direction::Rising => g0 < 0.0 && g1 >= 0.0,
            Direction::Falling => g0 > 0.0 && g1 <= 0.0,
            Direction::Either => (g0 < 0.0 && g1 >= 0.0) || (g0 > 0.0 && g1 <= 0.0),
        }
    }
}

/// Errors of the integrator.
#[derive(Debug, Clone, PartialEq)]
// The variant docs say what each field is; the field names carry the units.
#[allow(missing_docs)]
pub enum OdeError {
    /// The step size fell below the round-off limit at time `t`.
    StepTooSmall { t: f64, h: f64 },
    /// More than `Tolerances::max_steps` steps were attempted.
    TooManySteps { t: f64, steps: usize },
    /// The right-hand side produced a non-finite value at time `t`.
    NonFinite { t: f64 },
    /// `rtol` or `atol` is not a positive number.
    BadTolerances,
    /// The interval does not run forwards from a finite start.
    BadInterval { t0: f64, t_end: f64 },
    /// `h_max` or `event_tol` is not a positive number.
    BadStepLimits,
}

impl fmt::Display for OdeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OdeError::StepTooSmall { t, h } => {
                write!(f, "step size {h:e} too small at t = {t}")
            }
            OdeError::TooManySteps { t, steps } => {
                write!(f, "more than {steps} steps needed (stopped at t = {t})")
            }
            OdeError::NonFinite { t } => write!(f, "non-finite state at t = {t}"),
            OdeError::BadTolerances => {
                write!(f, "bad integrator input: rtol and atol must be positive")
            }
            OdeError::BadInterval { t0, t_end } => write!(
                f,
                "bad integrator input: need t_end > t0 (t0 = {t0}, t_end = {t_end})"
            ),
            OdeError::BadStepLimits => {
                write!(
                    f,
                    "bad integrator input: h_max and event_tol must be positive"
                )
            }
        }
    }
}

impl std::error::Error for OdeError {}

/// One accepted step with its continuous extension, valid on
/// `[t_start, t_end]` (after event location `t_end` may be shorter than the
/// full step).
#[derive(Debug, Clone)]
pub struct DenseStep {
    /// Start of the step.
    pub t_start: f64,
    /// End of the valid interval.
    pub t_end: f64,
    h: f64,
    rcont: [Vec<f64>; 5],
}

impl DenseStep {
    /// The interpolated solution at `t` (order 4, HNW I, II.6, eq. (6.12)
    /// ff.): `y(t_n + θh) = r1 + θ(r2 + (1−θ)(r3 + θ(r4 + (1−θ) r5)))`.
    pub fn eval(&self, t: f64, out: &mut [f64]) {
        let theta = (t - self.t_start) / self.h;
        let theta1 = 1.0 - theta;
        let [r1, r2, r3, r4, r5] = &self.rcont;
        for i in 0..out.len() {
            out[i] = r1[i] + theta * (r2[i] + theta1 * (r3[i] + theta * (r4[i] + theta1 * r5[i])));
        }
    }

    /// Convenience: the interpolated solution as a new vector.
    pub fn at(&self, t: f64) -> Vec<f64> {
        let mut y = vec![0.0; self.rcont[0].len()];
        self.eval(t, &mut y);
        y
    }
}

/// Counters of one integration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Accepted steps.
    pub accepted: usize,
    /// Rejected steps.
    pub rejected: usize,
    /// Right-hand side evaluations.
    pub evaluations: usize,
}

/// Where an integration stopped: at `t_end` or at a located event.
#[derive(Debug, Clone)]
pub struct Stop {
    /// Final time (`t_end`, or the located event time).
    pub t: f64,
    /// State at `t`.
    pub y: Vec<f64>,
    /// Index (in the `events` slice) of the event that stopped the
    /// integration, if any.
    pub event: Option<usize>,
    /// The step size the controller would have used next (useful to restart).
    pub h_next: f64,
    /// Counters.
    pub stats: Stats,
}

/// The initial value problem's start and the end of the interval.
#[derive(Debug, Clone, Copy)]
pub struct Interval<'a> {
    /// Start time.
    pub t0: f64,
    /// State at `t0`.
    pub y0: &'a [f64],
    /// End time, `> t0`.
    pub t_end: f64,
}

fn norm(v: &[f64], y: &[f64], tol: &Tolerances) -> f64 {
    let n = v.len().max(1) as f64;
    (v.iter()
        .zip(y)
        .map(|(vi, yi)| {
            let sc = tol.atol + tol.rtol * yi.abs();
            (vi / sc).powi(2)
        })
        .sum::<f64>()
        / n)
        .sqrt()
}

/// Starting step size (HNW I, II.4, "Starting step size").
fn initial_step<F>(rhs: &mut F, t0: f64, y0: &[f64], f0: &[f64], tol: &Tolerances, span: f64) -> f64
where
    F: FnMut(f64, &[f64], &mut [f64]),
{
    let d0 = norm(y0, y0, tol);
    let d1 = norm(f0, y0, tol);
    let mut h0 = if d0 < 1e-5 || d1 < 1e-5 {
        1e-6
    } else {
        0.01 * d0 / d1
    };
    h0 = h0.min(tol.h_max).min(span);
    let y1: Vec<f64> = y0.iter().zip(f0).map(|(y, f)| y + h0 * f).collect();
    let mut f1 = vec![0.0; y0.len()];
    rhs(t0 + h0, &y1, &mut f1);
    let diff: Vec<f64> = f1.iter().zip(f0).map(|(a, b)| a - b).collect();
    let d2 = norm(&diff, y0, tol) / h0;
    let dm = d1.max(d2);
    let h1 = if dm <= 1e-15 {
        (h0 * 1e-3).max(1e-6)
    } else {
        (0.01 / dm).powf(1.0 / 5.0)
    };
    (100.0 * h0).min(h1).min(tol.h_max).min(span)
}

/// The tolerances and the interval usable, or why not.
fn check_input(interval: &Interval<'_>, tol: &Tolerances) -> Result<(), OdeError> {
    let Interval { t0, t_end, .. } = *interval;
    if !(tol.rtol > 0.0 && tol.atol > 0.0 && tol.rtol.is_finite() && tol.atol.is_finite()) {
        return Err(OdeError::BadTolerances);
    }
    if t_end.is_nan() || t_end <= t0 || !t0.is_finite() {
        return Err(OdeError::BadInterval { t0, t_end });
    }
    if tol.h_max.is_nan() || tol.h_max <= 0.0 || tol.event_tol.is_nan() || tol.event_tol <= 0.0 {
        return Err(OdeError::BadStepLimits);
    }
    Ok(())
}

/// The stage derivatives `k1..k7` of one Dormand–Prince step; `k1` holds
/// `f(t, y)` at the step's start (the previous step's `k7`: "first same as last").
struct Stages {
    k: [Vec<f64>; 7],
    /// The intermediate state a stage is evaluated at.
    ys: Vec<f64>,
}

impl Stages {
    fn new(n: usize) -> Stages {
        Stages {
            k: std::array::from_fn(|_| vec![0.0; n]),
            ys: vec![0.0; n],
        }
    }

    /// Stages 2–7 of the step `h` from `(t, y)`, and the 5th-order solution
    /// `y1` at `t1` (`t + h`, or exactly `t_end` on the last step).
    fn step<F>(&mut self, rhs: &mut F, t: f64, y: &[f64], h: f64, t1: f64, y1: &mut [f64])
    where
        F: FnMut(f64, &[f64], &mut [f64]),
    {
        let [k1, k2, k3, k4, k5, k6, k7] = &mut self.k;
        let ys = &mut self.ys;
        let n = y.len();
        for i in 0..n {
            ys[i] = y[i] + h * A21 * k1[i];
        }
        rhs(t + C2 * h, ys, k2);
        for i in 0..n {
            ys[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
        }
        rhs(t + C3 * h, ys, k3);
        for i in 0..n {
            ys[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
        }
        rhs(t + C4 * h, ys, k4);
        for i in 0..n {
            ys[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
        }
        rhs(t + C5 * h, ys, k5);
        for i in 0..n {
            ys[i] =
                y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
        }
        rhs(t + h, ys, k6);
        for i in 0..n {
            y1[i] =
                y[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
        }
        rhs(t1, y1, k7);
    }

    /// The scaled error estimate of the step (see the module doc), or `None`
    /// when the new state or its derivative is not finite.
    fn error(&self, h: f64, y: &[f64], y1: &[f64], tol: &Tolerances) -> Option<f64> {
        let [k1, _, k3, k4, k5, k6, k7] = &self.k;
        let n = y.len();
        let mut err = 0.0;
        let mut finite = true;
        for i in 0..n {
            let e =
                h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
            let sc = tol.atol + tol.rtol * y[i].abs().max(y1[i].abs());
            err += (e / sc).powi(2);
            finite &= y1[i].is_finite() && k7[i].is_finite();
        }
        err = (err / n.max(1) as f64).sqrt();
        (finite && err.is_finite()).then_some(err)
    }

    /// The continuous extension of the accepted step from `(t, y)` to `(t1, y1)`.
    fn dense(&self, t: f64, y: &[f64], h: f64, t1: f64, y1: &[f64]) -> DenseStep {
        let [k1, _, k3, k4, k5, k6, k7] = &self.k;
        let n = y.len();
        let mut r5 = vec![0.0; n];
        let mut r2 = vec![0.0; n];
        let mut r3 = vec![0.0; n];
        let mut r4 = vec![0.0; n];
        for i in 0..n {
            let ydiff = y1[i] - y[i];
            let bspl = h * k1[i] - ydiff;
            r2[i] = ydiff;
            r3[i] = bspl;
            r4[i] = ydiff - h * k7[i] - bspl;
            r5[i] =
                h * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i]);
        }
        DenseStep {
            t_start: t,
            t_end: t1,
            h,
            rcont: [y.to_vec(), r2, r3, r4, r5],
        }
    }
}

/// The earliest event that crossed during the step `dense`, given the event
/// functions at its start (`g_prev`) and end (`g_new`): its index and located time.
fn earliest_event(
    events: &[Event<'_>],
    dense: &DenseStep,
    g_prev: &[f64],
    g_new: &[f64],
    event_tol: f64,
) -> Option<(usize, f64)> {
    let (t, t1) = (dense.t_start, dense.t_end);
    let mut hit: Option<(usize, f64)> = None;
    for (j, ev) in events.iter().enumerate() {
        if ev.crossed(g_prev[j], g_new[j]) {
            let te = locate(ev, dense, t, g_prev[j], t1, g_new[j], event_tol);
            if hit.is_none_or(|(_, tb)| te < tb) {
                hit = Some((j, te));
            }
        }
    }
    hit
}

/// The step after an accepted one with error `err` (HNW I, II.4, eq. (4.13));
/// no growth right after a rejection.
fn next_step(h: f64, err: f64, last_rejected: bool, h_max: f64) -> f64 {
    let fac = (SAFETY * err.max(1e-10).powf(-0.2))
        .clamp(FAC_MIN, if last_rejected { 1.0 } else { FAC_MAX });
    (h * fac).min(h_max)
}

/// The step to retry after a rejection with error `err`; `None`: the step gave non-finite
/// values, a strong rejection, and an error once the step is already tiny.
fn retry_step(h: f64, err: Option<f64>, t: f64) -> Result<f64, OdeError> {
    match err {
        Some(err) => Ok(h * (SAFETY * err.powf(-0.2)).max(FAC_MIN)),
        None if (h * FAC_MIN).abs() <= 1e-14 * t.abs().max(1e-300) => {
            Err(OdeError::NonFinite { t })
        }
        None => Ok(h * FAC_MIN),
    }
}

/// `k1 = f(t0, y0)` and the first step: the caller's `first_step`, or the HNW starting step
/// (one more evaluation).
fn start<F>(
    rhs: &mut F,
    interval: &Interval<'_>,
    tol: &Tolerances,
    k1: &mut [f64],
    stats: &mut Stats,
) -> Result<f64, OdeError>
where
    F: FnMut(f64, &[f64], &mut [f64]),
{
    let Interval { t0, y0, t_end } = *interval;
    rhs(t0, y0, k1);
    stats.evaluations += 1;
    if k1.iter().any(|v| !v.is_finite()) {
        return Err(OdeError::NonFinite { t: t0 });
    }
    Ok(match tol.first_step {
        Some(h) if h > 0.0 && h.is_finite() => h.min(tol.h_max),
        _ => {
            stats.evaluations += 1;
            initial_step(rhs, t0, y0, k1, tol, t_end - t0)
        }
    })
}

/// The step `h` from `t`, or what remains to `t_end` when that is about as long; true: the
/// step is the last.
fn clip_to_end(t: f64, h: f64, t_end: f64) -> Result<(f64, bool), OdeError> {
    let last = t + h * 1.0001 >= t_end;
    let h = if last { t_end - t } else { h };
    if h.abs() <= 1e-15 * t.abs().max(1e-300) * 10.0 {
        return Err(OdeError::StepTooSmall { t, h });
    }
    Ok((h, last))
}

/// Integrate `y' = rhs(t, y)` over `interval`.
///
/// `tol.first_step` is an optional first step (e.g. `Stop::h_next` of a
/// previous segment); without it the step is chosen by the HNW
/// starting-step algorithm. After every accepted step `observer` receives the step's dense
/// output (cut at the event time when an event stopped the step). The
/// integration stops at `t_end` or at the first located event.
pub fn integrate<F, O>(
    mut rhs: F,
    interval: &Interval<'_>,
    tol: &Tolerances,
    events: &[Event<'_>],
    mut observer: O,
) -> Result<Stop, OdeError>
where
    F: FnMut(f64, &[f64], &mut [f64]),
    O: FnMut(&DenseStep),
{
    check_input(interval, tol)?;
    let t_end = interval.t_end;
    let n = interval.y0.len();
    let mut stats = Stats::default();
    let mut t = interval.t0;
    let mut y = interval.y0.to_vec();
    let mut stages = Stages::new(n);
    let mut h = start(&mut rhs, interval, tol, &mut stages.k[0], &mut stats)?;
    let mut g_prev: Vec<f64> = events.iter().map(|e| (e.g)(t, &y)).collect();
    let mut y1 = vec![0.0; n];
    let mut last_rejected = false;
    let mut steps = 0usize;

    loop {
        steps += 1;
        if steps > tol.max_steps {
            let steps = tol.max_steps;
            return Err(OdeError::TooManySteps { t, steps });
        }
        let last;
        (h, last) = clip_to_end(t, h, t_end)?;
        let t1 = if last { t_end } else { t + h };
        stages.step(&mut rhs, t, &y, h, t1, &mut y1);
        stats.evaluations += 6;
        let err = match stages.error(h, &y, &y1, tol) {
            Some(err) if err <= 1.0 => err,
            err => {
                stats.rejected += 1;
                last_rejected = true;
                h = retry_step(h, err, t)?;
                continue;
            }
        };
        stats.accepted += 1;
        let mut dense = stages.dense(t, &y, h, t1, &y1);
        let g_new: Vec<f64> = events.iter().map(|e| (e.g)(t1, &y1)).collect();
        let hit = earliest_event(events, &dense, &g_prev, &g_new, tol.event_tol);
        let h_next = next_step(h, err, last_rejected, tol.h_max);
        if let Some((j, te)) = hit {
            dense.t_end = te;
            let ye = if te == t1 { y1.clone() } else { dense.at(te) };
            observer(&dense);
            let (t, y, event) = (te, ye, Some(j));
            return Ok(Stop {
                t,
                y,
                event,
                h_next,
                stats,
            });
        }
        observer(&dense);
        t = t1;
        std::mem::swap(&mut y, &mut y1);
        stages.k.swap(0, 6);
        g_prev = g_new;
        if last {
            return Ok(Stop {
                t,
                y,
                event: None,
                h_next,
                stats,
            });
        }
        h = h_next;
        last_rejected = false;
    }
}

/// Locate the zero of `g(t, y_dense(t))` in `[a, b]`, where `g(a) = ga` is on
/// the "before" side and `g(b) = gb` on the "after" side, with the Illinois
/// variant of regula falsi (bisection whenever the bracket fails to halve in
/// three trials). Returns the end of the final bracket on the "after" side,
/// i.e. a time at which the event has happened.
fn locate(ev: &Event<'_>, dense: &DenseStep, a: f64, ga: f64, b: f64, gb: f64, tol: f64) -> f64 {
    let before_negative = ga < 0.0;
    let after = |g: f64| if before_negative { g >= 0.0 } else { g <= 0.0 };
    let (mut a, mut ga, mut b, mut gb) = (a, ga, b, gb);
    let mut y = vec![0.0; dense.rcont[0].len()];
    let mut side = 0i32;
    let mut width_ref = b - a;
    let mut since_halved = 0;
    for _ in 0..300 {
        let width = b - a;
        if width <= tol.max(4.0 * f64::EPSILON * b.abs().max(a.abs())) {
            break;
        }
        let mut c = if gb != ga {
            (a * gb - b * ga) / (gb - ga)
        } else {
            0.5 * (a + b)
        };
        if since_halved >= 3 || !(c > a && c < b) {
            c = 0.5 * (a + b);
        }
        dense.eval(c, &mut y);
        let gc = (ev.g)(c, &y);
        if after(gc) {
            b = c;
            gb = gc;
            if side == -1 {
                ga *= 0.5;
            }
            side = -1;
        } else {
            a = c;
            ga = gc;
            if side == 1 {
                gb *= 0.5;
            }
            side = 1;
        }
        if b - a <= 0.5 * width_ref {
            width_ref = b - a;
            since_halved = 0;
        } else {
            since_halved += 1;
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tol(rtol: f64, atol: f64) -> Tolerances {
        Tolerances {
            rtol,
            atol,
            ..Tolerances::default()
        }
    }

    #[test]
    fn exponential_decay_to_tolerance() {
        for &rtol in &[1e-6, 1e-9, 1e-11] {
            let out = integrate(
                |_t, y, dy| dy[0] = -y[0],
                &Interval {
                    t0: 0.0,
                    y0: &[1.0],
                    t_end: 5.0,
                },
                &tol(rtol, rtol * 1e-3),
                &[],
                |_| {},
            )
            .unwrap();
            let exact = (-5.0f64).exp();
            let rel = (out.y[0] - exact).abs() / exact;
            // Global error is a modest multiple of the local tolerance.
            assert!(rel < 20.0 * rtol, "rtol {rtol}: rel error {rel}");
            assert_eq!(out.t, 5.0);
        }
    }

    #[test]
    fn harmonic_oscillator_ten_periods_and_dense_output() {
        let tend = 20.0 * std::f64::consts::PI;
        let mut worst_dense: f64 = 0.0;
        let out = integrate(
            |_t, y, dy| {
                dy[0] = y[1];
                dy[1] = -y[0];
            },
            &Interval {
                t0: 0.0,
                y0: &[1.0, 0.0],
                t_end: tend,
            },
            &tol(1e-10, 1e-12),
            &[],
            |step| {
                for k in 1..10 {
                    let t = step.t_start + (step.t_end - step.t_start) * k as f64 / 10.0;
                    let y = step.at(t);
                    worst_dense = worst_dense
                        .max((y[0] - t.cos()).abs())
                        .max((y[1] + t.sin()).abs());
                }
            },
        )
        .unwrap();
        assert!((out.y[0] - 1.0).abs() < 1e-8, "{}", out.y[0]);
        assert!(out.y[1].abs() < 1e-8, "{}", out.y[1]);
        assert!(worst_dense < 1e-8, "dense output error {worst_dense}");
        // Energy conserved to tolerance.
        let e = out.y[0].powi(2) + out.y[1].powi(2);
        assert!((e - 1.0).abs() < 1e-8);
    }

    #[test]
    fn dense_output_is_as_accurate_as_the_steps() {
        // At a loose tolerance (large steps) the order-4 continuous extension
        // must stay within a small multiple of the error at the step ends; a
        // wrong dense-output coefficient would show up as an O(h^4) error
        // far larger than the O(h^5)-controlled step error.
        for &rtol in &[1e-4, 1e-6] {
            let mut worst_node: f64 = 0.0;
            let mut worst_dense: f64 = 0.0;
            integrate(
                |t, y, dy| dy[0] = y[0] * t.cos(),
                &Interval {
                    t0: 0.0,
                    y0: &[1.0],
                    t_end: 10.0,
                },
                &tol(rtol, rtol),
                &[],
                |step| {
                    let exact = |t: f64| t.sin().exp();
                    worst_node = worst_node.max((step.at(step.t_end)[0] - exact(step.t_end)).abs());
                    for k in 1..20 {
                        let t = step.t_start + (step.t_end - step.t_start) * k as f64 / 20.0;
                        worst_dense = worst_dense.max((step.at(t)[0] - exact(t)).abs());
                    }
                },
            )
            .unwrap();
            assert!(
                worst_dense < 3.0 * worst_node.max(rtol),
                "rtol {rtol}: dense {worst_dense:e}, nodes {worst_node:e}"
            );
        }
    }

    #[test]
    fn event_location_is_accurate() {
        // x = cos t falls through zero at t = π/2; events on the dense output.
        let events = [Event::new(Direction::Falling, |_t, y: &[f64]| y[0])];
        let out = integrate(
            |_t, y, dy| {
                dy[0] = y[1];
                dy[1] = -y[0];
            },
            &Interval {
                t0: 0.0,
                y0: &[1.0, 0.0],
                t_end: 10.0,
            },
            &Tolerances {
                rtol: 1e-11,
                atol: 1e-13,
                event_tol: 1e-14,
                ..Tolerances::default()
            },
            &events,
            |_| {},
        )
        .unwrap();
        assert_eq!(out.event, Some(0));
        let err = (out.t - std::f64::consts::FRAC_PI_2).abs();
        assert!(err < 1e-10, "event time error {err}");
        assert!(out.y[0] <= 1e-10 && out.y[0] > -1e-10);

        // Rising direction does not trigger on a falling crossing...
        let events = [Event::new(Direction::Rising, |_t, y: &[f64]| y[0])];
        let out = integrate(
            |_t, y, dy| {
                dy[0] = y[1];
                dy[1] = -y[0];
            },
            &Interval {
                t0: 0.0,
                y0: &[1.0, 0.0],
                t_end: 4.0,
            },
            &tol(1e-10, 1e-12),
            &events,
            |_| {},
        )
        .unwrap();
        // ...but triggers at 3π/2 when the interval contains it.
        assert_eq!(out.event, None);
        let out = integrate(
            |_t, y, dy| {
                dy[0] = y[1];
                dy[1] = -y[0];
            },
            &Interval {
                t0: 0.0,
                y0: &[1.0, 0.0],
                t_end: 6.0,
            },
            &tol(1e-11, 1e-13),
            &events,
            |_| {},
        )
        .unwrap();
        assert_eq!(out.event, Some(0));
        assert!((out.t - 1.5 * std::f64::consts::PI).abs() < 1e-9);
    }

    #[test]
    fn earliest_of_two_events_wins_and_tiny_events_are_found() {
        // y' = 1: y crosses 0.3 before 0.30000001; both in the first big step.
        let events = [
            Event::new(Direction::Rising, |_t, y: &[f64]| y[0] - 0.300_000_01),
            Event::new(Direction::Rising, |_t, y: &[f64]| y[0] - 0.3),
        ];
        let out = integrate(
            |_t, _y, dy| dy[0] = 1.0,
            &Interval {
                t0: 0.0,
                y0: &[0.0],
                t_end: 1.0,
            },
            &tol(1e-9, 1e-12),
            &events,
            |_| {},
        )
        .unwrap();
        assert_eq!(out.event, Some(1));
        assert!((out.t - 0.3).abs() < 1e-12, "{}", out.t);
    }

    #[test]
    fn bad_input_is_rejected() {
        let r = integrate(
            |_t, _y, dy| dy[0] = 1.0,
            &Interval {
                t0: 1.0,
                y0: &[0.0],
                t_end: 0.5,
            },
            &tol(1e-9, 1e-12),
            &[],
            |_| {},
        );
        assert!(matches!(
            r,
            Err(OdeError::BadInterval {
                t0: 1.0,
                t_end: 0.5
            })
        ));
        assert_eq!(
            r.unwrap_err().to_string(),
            "bad integrator input: need t_end > t0 (t0 = 1, t_end = 0.5)"
        );
        let r = integrate(
            |_t, _y, dy| dy[0] = 1.0,
            &Interval {
                t0: 0.0,
                y0: &[0.0],
                t_end: 0.5,
            },
            &tol(0.0, 1e-12),
            &[],
            |_| {},
        );
        assert!(matches!(r, Err(OdeError::BadTolerances)));
    }
}
