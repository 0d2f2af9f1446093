//! Needle–tissue simulator: the combined model of the paper's section IV
//! (deformation phase of Mahvash & Dupont \[14\], insertion phase of Carra &
//! Avila-Vilchis \[16\]) with the switched velocity control (20)–(22), a
//! predicted rupture point, and an adaptive Dormand–Prince integrator.
//!
//! # State (units mm, s, N, mJ)
//! * `x`  — tip position relative to the tissue surface d₀, mm (negative
//!   while the needle approaches through air; depth once in contact);
//! * `v`  — tip velocity ẋ, mm/s;
//! * `f_f` — Dahl friction force, N (eq. (10); zero before rupture);
//! * `x_k` — elongation of the Maxwell spring of the modified Kelvin–Voigt
//!   element, mm, eq. (6): `ẋ_k + x_k/τ_s = ẋ` (integrated along the actual
//!   trajectory, so the deformation force is right when the velocity is not
//!   constant; at constant v it reproduces the closed form (9));
//! * `W`  — work done on the tissue, ∫ F dx, mJ;
//! * `W_u` — work done by the actuator, ∫ f_u dx, mJ (energy balance check).
//!
//! # Phases and tissue force F (eq. (12), plus the damping of eq. (18))
//! * approach (x < 0): F = 0;
//! * deformation (contact to rupture): F = f_n = f_s(x) + k·x_k;
//! * insertion (after rupture): F = f_f + c_k + b_s·ẋ.
//!
//! # Dynamics and control
//! `m·ẍ = f_u − F` with F ≥ 0 the force resisting the needle and f_u the
//! actuator force pushing it in. (The paper's eq. (14), `F − f_u = m·ẍ`,
//! uses the opposite sign convention for both forces; with its controller
//! f_u = F both give ẍ = 0.) The paper's switched control (20)–(22) is pure
//! feed-forward: it cancels the tissue force and so holds whatever velocity
//! the needle already has — it cannot bring the needle from rest to v. The
//! actuator here adds a first-order velocity loop:
//! `f_u = f_ff + m·(v_cmd − ẋ)/τ_a`, where `f_ff` is the feed-forward of the
//! phase (switched at the same events as (22)): with `feedforward = "state"`
//! the modelled tissue force of the current state (exact cancellation, so
//! ẋ = v_cmd·(1 − e^(−t/τ_a)) exactly), with `"paper"` eqs. (20)/(21)
//! literally (eq. (20) evaluates (9) at the commanded velocity), with
//! `"none"` no feed-forward. The needle starts at rest `standoff_mm` above
//! the surface so that the velocity has settled before contact.
//!
//! # Events
//! Contact (x = 0), rupture (criterion of [`rupture`], on the dense output)
//! and the final depth stop the integrator, which then restarts with the
//! next phase's right-hand side, so no step straddles a discontinuity.

pub mod model;
pub mod ode;
pub mod rupture;

pub use model::{Model, ModelError};

use ode::{Direction, Event, Tolerances};
use rupture::RuptureTest;
use serde::{Deserialize, Serialize};
use std::io::Write;

/// State vector indices.
const X: usize = 0;
const V: usize = 1;
const FF: usize = 2;
const XK: usize = 3;
const W: usize = 4;
const WU: usize = 5;
const N_STATE: usize = 6;

/// Simulation phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Moving through air towards the surface (x < 0).
    Approach,
    /// Deforming the tissue (contact to rupture).
    Deformation,
    /// Inside the tissue after rupture.
    Insertion,
}

impl Phase {
    /// Lower-case name (as in the CSV).
    pub fn as_str(self) -> &'static str {
        match self {
            Phase::Approach => "approach",
            Phase::Deformation => "deformation",
            Phase::Insertion => "insertion",
        }
    }
}

/// Errors of a simulation.
#[derive(Debug, thiserror::Error)]
// The variant docs say what each field is; the field names carry the units.
#[allow(missing_docs)]
pub enum SimError {
    /// The commanded velocity is not a positive number.
    #[error("invalid simulation input: velocity must be positive, got {velocity_mm_s} mm/s")]
    VelocityNotPositive { velocity_mm_s: f64 },
    /// The final depth is not a positive number.
    #[error("invalid simulation input: depth must be positive, got {depth_mm} mm")]
    DepthNotPositive { depth_mm: f64 },
    /// The integrator failed.
    #[error("integration failed: {0}")]
    Ode(#[from] ode::OdeError),
    /// The needle did not reach the final depth within the time limit
    /// (e.g. the velocity loop without feed-forward stalls against the
    /// tissue force).
    #[error("needle did not reach {depth_mm} mm within {t_max_s:.3} s (stopped at x = {x_mm:.4} mm, v = {v_mm_s:.4} mm/s)")]
    DidNotReachDepth {
        depth_mm: f64,
        t_max_s: f64,
        x_mm: f64,
        v_mm_s: f64,
    },
    /// The curves would hold more than [`MAX_CURVE_SAMPLES`] samples: `output.sample_dx_mm` is
    /// too fine for the depth (found before integrating, or when the needle moved slower than
    /// commanded and the samples piled up).
    #[error(
        "`output.sample_dx_mm` = {sample_dx_mm:e} mm needs {samples:.3e} curve samples at \
         {velocity_mm_s} mm/s to {depth_mm} mm, above the limit of {MAX_CURVE_SAMPLES}; make it \
         at least {min_sample_dx_mm:.3e} mm (or the depth smaller)"
    )]
    TooManySamples {
        sample_dx_mm: f64,
        samples: f64,
        velocity_mm_s: f64,
        depth_mm: f64,
        min_sample_dx_mm: f64,
    },
}

/// The most samples the curves of one simulation may hold (about 50 bytes each in memory and
/// 80 in the `--curves` CSV, so 50 MB and 80 MB): the bundled model's 0.1 mm over 50 mm of
/// travel is 500 samples, a 0.1 µm spacing still fits, and `sample_dx_mm = 1e-9` (which grew to
/// 11 GB) is refused at once.
pub const MAX_CURVE_SAMPLES: usize = 1_000_000;

/// The most integrator steps one phase of a simulation may take (each step costs a few
/// microseconds and no memory; the bound stops a tiny `integration.max_step_s` from running for
/// hours).
pub const MAX_INTEGRATOR_STEPS: usize = 2_000_000;

/// How many curve samples a simulation keeps: one every `output.sample_dx_mm / v` seconds, over
/// the time the needle takes at the commanded velocity to cross the standoff and reach the
/// depth, plus the actuator's time constant (a first-order velocity loop started from rest lags
/// its command by that).
pub fn curve_samples(model: &Model, velocity_mm_s: f64, depth_mm: f64) -> f64 {
    let travel_s =
        (model.actuator.standoff_mm + depth_mm) / velocity_mm_s + model.actuator.time_constant_s;
    travel_s * velocity_mm_s / model.output.sample_dx_mm
}

fn too_many_samples(model: &Model, velocity_mm_s: f64, depth_mm: f64, samples: f64) -> SimError {
    let dx = model.output.sample_dx_mm;
    SimError::TooManySamples {
        sample_dx_mm: dx,
        samples,
        velocity_mm_s,
        depth_mm,
        min_sample_dx_mm: dx * samples / MAX_CURVE_SAMPLES as f64,
    }
}

/// Sampled curves of one simulation (columns of the CSV export).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Curves {
    /// Time since the needle started from rest, s.
    pub t_s: Vec<f64>,
    /// Tip position relative to the tissue surface (depth when > 0), mm.
    pub x_mm: Vec<f64>,
    /// Tip velocity, mm/s.
    pub v_mm_s: Vec<f64>,
    /// Tissue force on the needle F, N.
    pub force_n: Vec<f64>,
    /// Dahl friction state f_f, N.
    pub friction_n: Vec<f64>,
    /// Actuator force f_u, N.
    pub control_n: Vec<f64>,
    /// Phase of each sample.
    pub phase: Vec<Phase>,
}

impl Curves {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    fn push(&mut self, t: f64, y: &[f64], force: f64, control: f64, phase: Phase) {
        self.t_s.push(t);
        self.x_mm.push(y[X]);
        self.v_mm_s.push(y[V]);
        self.force_n.push(force);
        self.friction_n.push(y[FF]);
        self.control_n.push(control);
        self.phase.push(phase);
    }

    /// Write the curves as CSV with header
    /// `t_s,x_mm,v_mm_s,force_n,friction_n,control_n,phase`.
    pub fn write_csv<Wr: Write>(&self, mut w: Wr) -> std::io::Result<()> {
        writeln!(w, "t_s,x_mm,v_mm_s,force_n,friction_n,control_n,phase")?;
        for i in 0..self.len() {
            writeln!(
                w,
                "{},{},{},{},{},{},{}",
                self.t_s[i],
                self.x_mm[i],
                self.v_mm_s[i],
                self.force_n[i],
                self.friction_n[i],
                self.control_n[i],
                self.phase[i].as_str()
            )?;
        }
        Ok(())
    }

    /// The CSV as a string.
    pub fn to_csv_string(&self) -> String {
        let mut buf = Vec::new();
        self.write_csv(&mut buf)
            .expect("writing to a Vec cannot fail");
        String::from_utf8(buf).expect("CSV is ASCII")
    }
}

/// The rupture event of a simulation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RuptureEvent {
    /// Depth below the surface at rupture, δ_r, mm.
    pub depth_mm: f64,
    /// Needle force just before rupture (the peak of the deformation
    /// phase), N.
    pub force_n: f64,
    /// Time from contact to rupture, s.
    pub time_s: f64,
    /// Work on the tissue from contact to rupture, ∫ f_n dx, mJ.
    pub work_mj: f64,
    /// Recoverable elastic energy at rupture, ∫ f_s dx + ½ k x_k², mJ.
    pub stored_energy_mj: f64,
    /// Saturation velocity v_s = 5·δ_r/τ_s (eq. (4)), mm/s.
    pub saturation_velocity_mm_s: f64,
}

/// Result of one simulated insertion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Simulation {
    /// Commanded insertion velocity, mm/s.
    pub velocity_mm_s: f64,
    /// Final depth below the surface, mm.
    pub depth_mm: f64,
    /// Time of first contact with the surface, s since start.
    pub contact_time_s: f64,
    /// The rupture, if it happened before the final depth.
    pub rupture: Option<RuptureEvent>,
    /// Tissue force at the final depth, N.
    pub final_force_n: f64,
    /// Velocity at the final depth, mm/s.
    pub final_velocity_mm_s: f64,
    /// Time at the final depth, s since start.
    pub final_time_s: f64,
    /// Work on the tissue from contact to the final depth, mJ.
    pub total_work_mj: f64,
    /// Work done by the actuator from start to the final depth, mJ.
    pub actuator_work_mj: f64,
    /// Accepted integrator steps (all phases).
    pub steps: usize,
    /// Sampled curves.
    pub curves: Curves,
}

/// One row of the per-velocity result table (`--json` `results`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Commanded velocity, mm/s.
    pub velocity_mm_s: f64,
    /// Rupture depth δ_r, mm (None: no rupture before the final depth).
    pub rupture_depth_mm: Option<f64>,
    /// Force at rupture, N.
    pub rupture_force_n: Option<f64>,
    /// Time from contact to rupture, s.
    pub rupture_time_s: Option<f64>,
    /// ∫ F dx from contact to rupture, mJ.
    pub work_to_rupture_mj: Option<f64>,
    /// v_s = 5·δ_r/τ_s, mm/s.
    pub saturation_velocity_mm_s: Option<f64>,
    /// Final depth, mm.
    pub final_depth_mm: f64,
    /// Force at the final depth, N.
    pub final_force_n: f64,
}

impl Simulation {
    /// The table row of this simulation.
    pub fn summary(&self) -> Summary {
        Summary {
            velocity_mm_s: self.velocity_mm_s,
            rupture_depth_mm: self.rupture.map(|r| r.depth_mm),
            rupture_force_n: self.rupture.map(|r| r.force_n),
            rupture_time_s: self.rupture.map(|r| r.time_s),
            work_to_rupture_mj: self.rupture.map(|r| r.work_mj),
            saturation_velocity_mm_s: self.rupture.map(|r| r.saturation_velocity_mm_s),
            final_depth_mm: self.depth_mm,
            final_force_n: self.final_force_n,
        }
    }
}

/// The plant: force laws, control and right-hand side for one commanded
/// velocity.
struct Plant<'m> {
    model: &'m Model,
    v_cmd: f64,
    bs: f64,
    /// 1000/m: N → mm/s² per kg.
    inv_m: f64,
}

impl Plant<'_> {
    fn force(&self, phase: Phase, y: &[f64]) -> f64 {
        let d = &self.model.deformation;
        let ins = &self.model.insertion;
        match phase {
            Phase::Approach => 0.0,
            Phase::Deformation => d.fs(y[X].max(0.0)) + d.k_n_per_mm * y[XK],
            Phase::Insertion => y[FF] + ins.ck_n + self.bs * y[V],
        }
    }

    fn feedforward(&self, phase: Phase, y: &[f64]) -> f64 {
        match self.model.actuator.feedforward {
            model::Feedforward::State => self.force(phase, y),
            model::Feedforward::Paper => match phase {
                Phase::Approach => 0.0,
                // Eq. (20): closed form (9) at the commanded velocity.
                Phase::Deformation => self
                    .model
                    .deformation
                    .fn_closed_form(y[X].max(0.0), self.v_cmd),
                // Eq. (21).
                Phase::Insertion => self.force(phase, y),
            },
            model::Feedforward::None => 0.0,
        }
    }

    fn control(&self, phase: Phase, y: &[f64]) -> f64 {
        let a = &self.model.actuator;
        self.feedforward(phase, y)
            + a.moving_mass_kg * (self.v_cmd - y[V]) / a.time_constant_s * 1e-3
    }

    fn rhs(&self, phase: Phase, y: &[f64], dy: &mut [f64]) {
        let f = self.force(phase, y);
        let ff = self.feedforward(phase, y);
        let a = &self.model.actuator;
        let v = y[V];
        dy[X] = v;
        // m·ẍ = f_u − F, written so that exact feed-forward cancels exactly.
        dy[V] = (ff - f) * self.inv_m + (self.v_cmd - v) / a.time_constant_s;
        dy[FF] = match phase {
            Phase::Insertion => {
                let ins = &self.model.insertion;
                ins.sigma_n_per_mm * (1.0 - y[FF] / ins.dp_n) * v
            }
            _ => 0.0,
        };
        dy[XK] = match phase {
            Phase::Deformation => v - y[XK] / self.model.deformation.tau_s_s,
            _ => 0.0,
        };
        dy[W] = f * v;
        dy[WU] = self.control(phase, y) * v;
    }
}

/// The curve samples of one simulation: one every `dt_s` seconds of the
/// dense output, at most [`MAX_CURVE_SAMPLES`].
struct Sampler {
    dt_s: f64,
    /// Index of the next sample time `next_k · dt_s`.
    next_k: u64,
    curves: Curves,
    /// Set when the curves reach MAX_CURVE_SAMPLES although the estimate said they would not
    /// (a needle slower than commanded): sampling stops and the simulation is refused.
    overflowed: bool,
}

impl Sampler {
    /// One sample of the state `y` at `t_s`, with the force and control of `phase`.
    fn push(&mut self, plant: &Plant<'_>, phase: Phase, t_s: f64, y: &[f64]) {
        let (force, control) = (plant.force(phase, y), plant.control(phase, y));
        self.curves.push(t_s, y, force, control, phase);
    }

    /// The samples that fall in the accepted step `step`.
    fn observe(&mut self, plant: &Plant<'_>, phase: Phase, step: &ode::DenseStep) {
        let mut ys = vec![0.0; N_STATE];
        loop {
            let tk = self.next_k as f64 * self.dt_s;
            if tk >= step.t_end || self.curves.len() >= MAX_CURVE_SAMPLES {
                self.overflowed |= self.curves.len() >= MAX_CURVE_SAMPLES;
                break;
            }
            if tk >= step.t_start {
                step.eval(tk, &mut ys);
                self.push(plant, phase, tk, &ys);
            }
            self.next_k += 1;
        }
    }
}

/// How the integration of one phase ended.
enum PhaseEnd {
    /// The time limit, before any event.
    TimeLimit,
    /// The final depth.
    FinalDepth,
    /// The phase's own event: contact or rupture.
    Switch,
}

/// One simulation in progress: the plant, the integrator's state and what has been recorded.
struct Run<'m> {
    plant: Plant<'m>,
    rupture_test: RuptureTest,
    depth_mm: f64,
    /// No phase integrates past this time (s since start).
    t_max_s: f64,
    tol: Tolerances,
    t_s: f64,
    y: Vec<f64>,
    phase: Phase,
    contact_time_s: f64,
    work_at_contact_mj: f64,
    rupture: Option<RuptureEvent>,
    /// Accepted integrator steps of the phases so far.
    steps: usize,
    sampler: Sampler,
}

/// The velocity and depth usable, or why not.
fn check_input(velocity_mm_s: f64, depth_mm: f64) -> Result<(), SimError> {
    if !(velocity_mm_s > 0.0 && velocity_mm_s.is_finite()) {
        return Err(SimError::VelocityNotPositive { velocity_mm_s });
    }
    if !(depth_mm > 0.0 && depth_mm.is_finite()) {
        return Err(SimError::DepthNotPositive { depth_mm });
    }
    Ok(())
}

/// The events of `phase`: the first ends the phase (contact or rupture), the
/// last is the final depth.
fn phase_events<'p>(
    plant: &'p Plant<'_>,
    rupture_test: RuptureTest,
    phase: Phase,
    work_at_contact_mj: f64,
    depth_mm: f64,
) -> Vec<Event<'p>> {
    let mut events: Vec<Event<'_>> = Vec::new();
    match phase {
        Phase::Approach => events.push(Event::new(Direction::Rising, |_t, y: &[f64]| y[X])),
        Phase::Deformation => events.push(Event::new(Direction::Rising, move |_t, y: &[f64]| {
            let f = plant.force(Phase::Deformation, y);
            rupture_test.g(plant.model, y[X], y[XK], f, y[W] - work_at_contact_mj)
        })),
        Phase::Insertion => {}
    }
    events.push(Event::new(Direction::Rising, move |_t, y: &[f64]| {
        y[X] - depth_mm
    }));
    events
}

impl<'m> Run<'m> {
    /// The needle at rest `standoff_mm` above the surface (or on it).
    fn new(model: &'m Model, velocity_mm_s: f64, depth_mm: f64) -> Run<'m> {
        let plant = Plant {
            model,
            v_cmd: velocity_mm_s,
            bs: model.insertion.bs_n_s_per_mm(),
            inv_m: 1e3 / model.actuator.moving_mass_kg,
        };
        let tau_a = model.actuator.time_constant_s;
        let standoff = model.actuator.standoff_mm;
        let mut y = vec![0.0; N_STATE];
        y[X] = -standoff;
        let in_air = standoff > 0.0;
        Run {
            plant,
            rupture_test: RuptureTest::new(model, velocity_mm_s),
            depth_mm,
            t_max_s: 10.0 * (standoff + depth_mm) / velocity_mm_s + 100.0 * tau_a + 1.0,
            tol: Tolerances {
                rtol: model.integration.rtol,
                atol: model.integration.atol,
                h_max: model.integration.max_step_s,
                event_tol: model.integration.event_tol_s,
                max_steps: MAX_INTEGRATOR_STEPS,
                first_step: None,
            },
            t_s: 0.0,
            y,
            phase: if in_air {
                Phase::Approach
            } else {
                Phase::Deformation
            },
            contact_time_s: if in_air { f64::NAN } else { 0.0 },
            work_at_contact_mj: 0.0,
            rupture: None,
            steps: 0,
            sampler: Sampler {
                dt_s: model.output.sample_dx_mm / velocity_mm_s,
                next_k: 0,
                curves: Curves::default(),
                overflowed: false,
            },
        }
    }

    /// Integrate the current phase until its event, the final depth or the time limit,
    /// sampling the curves on the way; the next phase restarts with the step it ended with.
    fn integrate_phase(&mut self) -> Result<PhaseEnd, SimError> {
        let phase = self.phase;
        let plant = &self.plant;
        let events = phase_events(
            plant,
            self.rupture_test,
            phase,
            self.work_at_contact_mj,
            self.depth_mm,
        );
        let end_index = events.len() - 1;
        let interval = ode::Interval {
            t0: self.t_s,
            y0: &self.y,
            t_end: self.t_max_s,
        };
        let sampler = &mut self.sampler;
        let stop = ode::integrate(
            |_t, y, dy| plant.rhs(phase, y, dy),
            &interval,
            &self.tol,
            &events,
            |step| sampler.observe(plant, phase, step),
        )?;
        if self.sampler.overflowed {
            // The samples the curves would have needed up to where this phase ended.
            let needed = (stop.t / self.sampler.dt_s).max(MAX_CURVE_SAMPLES as f64 + 1.0);
            let (model, v) = (self.plant.model, self.plant.v_cmd);
            return Err(too_many_samples(model, v, self.depth_mm, needed));
        }
        self.steps += stop.stats.accepted;
        self.t_s = stop.t;
        self.y = stop.y;
        self.tol.first_step = Some(stop.h_next);
        Ok(match stop.event {
            None => PhaseEnd::TimeLimit,
            Some(i) if i == end_index => PhaseEnd::FinalDepth,
            Some(_) => PhaseEnd::Switch,
        })
    }

    /// Contact: the needle tip reaches the surface d₀.
    fn contact(&mut self) {
        self.sampler
            .push(&self.plant, Phase::Approach, self.t_s, &self.y);
        self.contact_time_s = self.t_s;
        self.work_at_contact_mj = self.y[W];
        self.phase = Phase::Deformation;
        self.sampler
            .push(&self.plant, self.phase, self.t_s, &self.y);
    }

    /// Rupture: recorded, then the insertion phase starts.
    fn rupture(&mut self) {
        let (t, y) = (self.t_s, &self.y);
        let model = self.plant.model;
        self.sampler.push(&self.plant, Phase::Deformation, t, y);
        let depth = y[X];
        self.rupture = Some(RuptureEvent {
            depth_mm: depth,
            force_n: self.plant.force(Phase::Deformation, y),
            time_s: t - self.contact_time_s,
            work_mj: y[W] - self.work_at_contact_mj,
            stored_energy_mj: rupture::stored_energy_mj(model, depth, y[XK]),
            saturation_velocity_mm_s: 5.0 * depth / model.deformation.tau_s_s,
        });
        // Eq. (11)/(12): the friction state starts at zero, the
        // cutting force and damping switch on.
        self.phase = Phase::Insertion;
        self.y[FF] = 0.0;
        self.sampler
            .push(&self.plant, self.phase, self.t_s, &self.y);
    }

    /// The result at the final depth.
    fn finish(mut self) -> Simulation {
        let y = &self.y;
        self.sampler.push(&self.plant, self.phase, self.t_s, y);
        Simulation {
            velocity_mm_s: self.plant.v_cmd,
            depth_mm: self.depth_mm,
            contact_time_s: self.contact_time_s,
            rupture: self.rupture,
            final_force_n: self.plant.force(self.phase, y),
            final_velocity_mm_s: y[V],
            final_time_s: self.t_s,
            total_work_mj: y[W] - self.work_at_contact_mj,
            actuator_work_mj: y[WU],
            steps: self.steps,
            curves: self.sampler.curves,
        }
    }
}

/// Simulate one insertion at commanded velocity `velocity_mm_s` (mm/s) to a
/// final tip depth `depth_mm` (mm below the surface).
pub fn simulate(model: &Model, velocity_mm_s: f64, depth_mm: f64) -> Result<Simulation, SimError> {
    check_input(velocity_mm_s, depth_mm)?;
    let expected_samples = curve_samples(model, velocity_mm_s, depth_mm);
    if expected_samples > MAX_CURVE_SAMPLES as f64 {
        return Err(too_many_samples(
            model,
            velocity_mm_s,
            depth_mm,
            expected_samples,
        ));
    }
    let mut run = Run::new(model, velocity_mm_s, depth_mm);
    loop {
        match run.integrate_phase()? {
            PhaseEnd::TimeLimit => {
                return Err(SimError::DidNotReachDepth {
                    depth_mm,
                    t_max_s: run.t_max_s,
                    x_mm: run.y[X],
                    v_mm_s: run.y[V],
                })
            }
            PhaseEnd::FinalDepth => return Ok(run.finish()),
            PhaseEnd::Switch => match run.phase {
                Phase::Approach => run.contact(),
                Phase::Deformation => run.rupture(),
                Phase::Insertion => {
                    unreachable!("the insertion phase has only the final-depth event")
                }
            },
        }
    }
}

/// Simulate several velocities to the same depth.
pub fn simulate_many(
    model: &Model,
    velocities_mm_s: &[f64],
    depth_mm: f64,
) -> Result<Vec<Simulation>, SimError> {
    velocities_mm_s
        .iter()
        .map(|&v| simulate(model, v, depth_mm))
        .collect()
}

/// The `--json` document: `{"model": <model>, "results": [<summary>...]}`.
pub fn report_json(model: &Model, sims: &[Simulation]) -> serde_json::Value {
    serde_json::json!({
        "model": model,
        "results": sims.iter().map(Simulation::summary).collect::<Vec<_>>(),
    })
}

#[cfg(test)]
mod tests {
    use super::model::{Criterion, EnergyMeasure, Feedforward, ForceCriterion, PointsCriterion};
    use super::*;

    fn bundled() -> Model {
        Model::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/models/bevel-pig.toml"
        ))
        .unwrap()
    }

    #[test]
    fn a_too_fine_sampling_is_refused_before_integrating() {
        let mut m = bundled();
        m.output.sample_dx_mm = 1e-9;
        let started = std::time::Instant::now();
        let err = simulate(&m, 10.0, 40.0).unwrap_err();
        assert!(started.elapsed().as_secs_f64() < 1.0, "refused at once");
        let SimError::TooManySamples {
            samples,
            min_sample_dx_mm,
            ..
        } = err
        else {
            panic!("{err}")
        };
        // 10 mm standoff + 40 mm depth + 10 mm/s × τ of lag, every 1e-9 mm.
        let expected = (50.0 + 10.0 * m.actuator.time_constant_s) / 1e-9;
        assert!((samples / expected - 1.0).abs() < 1e-12, "{samples}");
        let msg = err.to_string();
        for word in ["output.sample_dx_mm", "1000000", "10 mm/s", "40 mm"] {
            assert!(msg.contains(word), "`{msg}` lacks `{word}`");
        }
        // The estimate is not exact (the samples at contact, rupture and the final depth come
        // on top, and the needle need not keep to its command): a spacing just above the
        // proposed one may be stopped by the limit on the samples themselves; twice it runs
        // and stays within the limit.
        m.output.sample_dx_mm = min_sample_dx_mm * 1.000_001;
        match simulate(&m, 10.0, 40.0) {
            Err(SimError::TooManySamples { samples, .. }) => {
                assert!(samples > MAX_CURVE_SAMPLES as f64, "{samples}")
            }
            Err(e) => panic!("{e}"),
            Ok(sim) => assert!(sim.curves.len() <= MAX_CURVE_SAMPLES),
        }
        m.output.sample_dx_mm = 2.0 * min_sample_dx_mm;
        let sim = simulate(&m, 10.0, 40.0).unwrap();
        assert!(
            sim.curves.len() <= MAX_CURVE_SAMPLES,
            "{}",
            sim.curves.len()
        );
        assert!(
            sim.curves.len() > MAX_CURVE_SAMPLES / 4,
            "{}",
            sim.curves.len()
        );
    }

    /// The bundled model with rupture pushed out of the way (force
    /// threshold far above anything reached), to test the deformation
    /// phase over a long range.
    fn no_rupture(mut m: Model) -> Model {
        m.rupture.criterion = Criterion::Force;
        m.rupture.force = Some(ForceCriterion {
            critical_force_n: 1e9,
        });
        m
    }

    #[test]
    fn deformation_force_matches_closed_form_9() {
        let m = no_rupture(bundled());
        for &v in &[1.0, 4.0, 10.0, 40.0, 100.0] {
            let s = simulate(&m, v, 30.0).unwrap();
            assert!(s.rupture.is_none());
            let c = &s.curves;
            let mut checked = 0;
            let mut worst: f64 = 0.0;
            for i in 0..c.len() {
                if c.phase[i] == Phase::Deformation && c.x_mm[i] > 0.01 {
                    let exact = m.deformation.fn_closed_form(c.x_mm[i], v);
                    let rel = (c.force_n[i] - exact).abs() / exact;
                    worst = worst.max(rel);
                    checked += 1;
                }
            }
            assert!(checked > 100, "{checked}");
            assert!(worst <= 1e-6, "v = {v}: worst relative error {worst:e}");
            let exact = m.deformation.fn_closed_form(30.0, v);
            assert!((s.final_force_n - exact).abs() / exact <= 1e-6);
        }
    }

    #[test]
    fn paper_feedforward_also_matches_closed_form_and_holds_velocity() {
        let mut m = no_rupture(bundled());
        m.actuator.feedforward = Feedforward::Paper;
        let s = simulate(&m, 40.0, 20.0).unwrap();
        let exact = m.deformation.fn_closed_form(20.0, 40.0);
        assert!((s.final_force_n - exact).abs() / exact <= 1e-6);
        assert!((s.final_velocity_mm_s - 40.0).abs() < 1e-6);
    }

    #[test]
    fn kelvin_voigt_state_follows_a_changing_velocity() {
        // With no feed-forward the tissue force slows the needle, so the
        // velocity is not constant; the integrated x_k must then differ from
        // the constant-velocity closed form, and agree with an independent
        // fixed-step integration of eq. (6) along the simulated x(t).
        let mut m = no_rupture(bundled());
        m.actuator.feedforward = Feedforward::None;
        m.actuator.time_constant_s = 0.02;
        m.actuator.moving_mass_kg = 5.0;
        m.output.sample_dx_mm = 0.01;
        let v = 10.0;
        let s = simulate(&m, v, 8.0).unwrap();
        let c = &s.curves;
        // Velocity sags below the command inside the tissue.
        assert!(s.final_velocity_mm_s < v - 0.1, "{}", s.final_velocity_mm_s);
        // Independent: x_k from eq. (6) by the trapezoid rule on the samples.
        let d = &m.deformation;
        let mut xk = 0.0;
        let i0 = c
            .phase
            .iter()
            .position(|p| *p == Phase::Deformation)
            .unwrap();
        for i in i0 + 1..c.len() {
            let dt = c.t_s[i] - c.t_s[i - 1];
            if dt <= 0.0 {
                continue;
            }
            let dx = c.x_mm[i] - c.x_mm[i - 1];
            // Exact exponential integrator for ẋ_k = ẋ − x_k/τ with ẋ ≈ dx/dt.
            let a = (-dt / d.tau_s_s).exp();
            xk = xk * a + dx / dt * d.tau_s_s * (1.0 - a);
        }
        let f_indep = d.fs(8.0) + d.k_n_per_mm * xk;
        assert!(
            (s.final_force_n - f_indep).abs() < 1e-4,
            "{} vs {}",
            s.final_force_n,
            f_indep
        );
        let f_closed = d.fn_closed_form(8.0, v);
        assert!((s.final_force_n - f_closed).abs() > 1e-3);
    }

    #[test]
    fn dahl_state_matches_closed_form() {
        let m = bundled();
        for &v in &[4.0, 10.0, 100.0] {
            let s = simulate(&m, v, 40.0).unwrap();
            let r = s.rupture.expect("ruptures before 40 mm");
            let (dp, sigma) = (m.insertion.dp_n, m.insertion.sigma_n_per_mm);
            let c = &s.curves;
            let mut checked = 0;
            for i in 0..c.len() {
                if c.phase[i] == Phase::Insertion {
                    let dx = c.x_mm[i] - r.depth_mm;
                    let exact = dp * (1.0 - (-sigma * dx / dp).exp());
                    assert!(
                        (c.friction_n[i] - exact).abs() <= 1e-6 * exact.max(1e-3),
                        "v {v} dx {dx}"
                    );
                    checked += 1;
                }
            }
            assert!(checked > 100);
            // Force at the final depth: f_f + c_k + b_s·v.
            let dx = 40.0 - r.depth_mm;
            let f = dp * (1.0 - (-sigma * dx / dp).exp())
                + m.insertion.ck_n
                + m.insertion.bs_n_s_per_mm() * v;
            assert!((s.final_force_n - f).abs() < 1e-6 * f);
        }
    }

    #[test]
    fn work_integral_balances() {
        let m = bundled();
        let d = &m.deformation;
        let ins = &m.insertion;
        for &v in &[1.0, 10.0, 100.0] {
            let s = simulate(&m, v, 40.0).unwrap();
            let r = s.rupture.unwrap();
            // (a) Closed form of ∫_0^δ f_n dx at constant v.
            let vt = v * d.tau_s_s;
            let w_def = d.fs_integral(r.depth_mm)
                + d.k_n_per_mm * vt * (r.depth_mm - vt * (1.0 - (-r.depth_mm / vt).exp()));
            assert!(
                (r.work_mj - w_def).abs() <= 1e-7 * w_def,
                "v {v}: {} vs {}",
                r.work_mj,
                w_def
            );
            // Closed form of ∫ (f_f + c_k + b_s v) dx over the insertion.
            let l = 40.0 - r.depth_mm;
            let (dp, sg) = (ins.dp_n, ins.sigma_n_per_mm);
            let w_ins = dp * l - dp * dp / sg * (1.0 - (-sg * l / dp).exp())
                + (ins.ck_n + ins.bs_n_s_per_mm() * v) * l;
            assert!((s.total_work_mj - (w_def + w_ins)).abs() <= 1e-7 * (w_def + w_ins));
            // (b) Independent quadrature of the sampled force over depth
            // (trapezoid; the force jump at rupture appears as two rows at
            // the same depth and contributes nothing).
            let c = &s.curves;
            let mut q = 0.0;
            for i in 1..c.len() {
                if c.phase[i] != Phase::Approach && c.phase[i - 1] != Phase::Approach {
                    q += 0.5 * (c.force_n[i] + c.force_n[i - 1]) * (c.x_mm[i] - c.x_mm[i - 1]);
                }
            }
            assert!(
                (q - s.total_work_mj).abs() <= 1e-4 * s.total_work_mj,
                "v {v}: {q} vs {}",
                s.total_work_mj
            );
            // (c) Actuator energy = kinetic energy + work on the tissue.
            let ke = 0.5 * m.actuator.moving_mass_kg * s.final_velocity_mm_s.powi(2) * 1e-3;
            assert!(
                (s.actuator_work_mj - (ke + s.total_work_mj)).abs() <= 1e-7 * s.actuator_work_mj
            );
        }
    }

    #[test]
    fn contact_event_is_located_accurately() {
        let m = bundled();
        let (s0, tau) = (m.actuator.standoff_mm, m.actuator.time_constant_s);
        for &v in &[1.0, 100.0] {
            let s = simulate(&m, v, 1.0).unwrap();
            // x(t) = −s0 + v(t − τ(1 − e^(−t/τ))) = 0, by Newton.
            let mut t = s0 / v + tau;
            for _ in 0..50 {
                let g = -s0 + v * (t - tau * (1.0 - (-t / tau).exp()));
                let dg = v * (1.0 - (-t / tau).exp());
                t -= g / dg;
            }
            assert!(
                (s.contact_time_s - t).abs() < 1e-9,
                "v {v}: {} vs {t}",
                s.contact_time_s
            );
        }
    }

    #[test]
    fn points_and_force_criteria_hit_their_targets() {
        let mut m = bundled();
        m.rupture.criterion = Criterion::Points;
        m.rupture.points = Some(PointsCriterion {
            velocity_mm_s: vec![1.0, 10.0, 100.0],
            depth_mm: vec![12.0, 10.0, 6.0],
        });
        let s = simulate(&m, 10f64.sqrt(), 20.0).unwrap();
        assert!((s.rupture.unwrap().depth_mm - 11.0).abs() < 1e-9);
        let s = simulate(&m, 100.0, 20.0).unwrap();
        assert!((s.rupture.unwrap().depth_mm - 6.0).abs() < 1e-9);

        let mut m = bundled();
        m.rupture.criterion = Criterion::Force;
        m.rupture.force = Some(ForceCriterion {
            critical_force_n: 1.2,
        });
        for &v in &[1.0, 10.0, 100.0] {
            let r = simulate(&m, v, 30.0).unwrap().rupture.unwrap();
            assert!((r.force_n - 1.2).abs() < 1e-9, "{}", r.force_n);
        }
    }

    #[test]
    fn energy_criterion_is_calibrated_and_reached() {
        let m = bundled();
        let e = m.rupture.energy.clone().unwrap();
        assert_eq!(e.measure, EnergyMeasure::Stored);
        // Calibration: rupture at 10 mm at 1 mm/s (see the model file).
        let r = simulate(&m, 1.0, 30.0).unwrap().rupture.unwrap();
        assert!((r.depth_mm - 10.0).abs() < 0.01, "{}", r.depth_mm);
        for &v in &[1.0, 10.0, 100.0] {
            let r = simulate(&m, v, 30.0).unwrap().rupture.unwrap();
            assert!((r.stored_energy_mj - e.critical_energy_mj).abs() < 1e-9);
            assert!(
                (r.saturation_velocity_mm_s - 5.0 * r.depth_mm / m.deformation.tau_s_s).abs()
                    < 1e-12
            );
            assert!(
                (r.time_s - r.depth_mm / v).abs() < 1e-6,
                "constant velocity in the tissue"
            );
        }
    }

    #[test]
    fn velocity_is_held_through_both_phases() {
        // Eqs. (20)–(22): constant velocity in deformation and insertion.
        let m = bundled();
        for &v in &[1.0, 100.0] {
            let s = simulate(&m, v, 40.0).unwrap();
            let c = &s.curves;
            for i in 0..c.len() {
                if c.phase[i] != Phase::Approach {
                    assert!(
                        (c.v_mm_s[i] - v).abs() < 1e-8 * v,
                        "v {v} at x {}",
                        c.x_mm[i]
                    );
                }
            }
        }
    }

    // ----- The paper's qualitative results under the bundled model. -----

    #[test]
    fn rupture_depth_falls_as_velocity_rises() {
        let m = bundled();
        let vs = [1.0, 4.0, 10.0, 40.0, 80.0, 100.0];
        let depths: Vec<f64> = vs
            .iter()
            .map(|&v| simulate(&m, v, 30.0).unwrap().rupture.unwrap().depth_mm)
            .collect();
        for w in depths.windows(2) {
            assert!(w[1] < w[0], "{depths:?}");
        }
    }

    #[test]
    fn insertion_force_higher_at_100_than_at_10_mm_s() {
        // The paper's remark on Fig. 8.
        let m = bundled();
        for &d in &[15.0, 20.0, 30.0, 40.0] {
            let slow = simulate(&m, 10.0, d).unwrap();
            let fast = simulate(&m, 100.0, d).unwrap();
            assert!(slow.rupture.is_some() && fast.rupture.is_some());
            assert!(
                fast.final_force_n > slow.final_force_n,
                "at {d} mm: {} vs {}",
                fast.final_force_n,
                slow.final_force_n
            );
        }
    }

    #[test]
    fn documented_rupture_force_is_not_monotone_in_velocity() {
        // The paper claims (Fig. 7, Fact 1, MIPC ii) that the rupture force
        // falls as the velocity rises. With Table 1's literal parameters and
        // the stored-energy criterion it does not, over 1-100 mm/s: it RISES
        // from 1.283 N at 1 mm/s to a maximum of ~1.36 N near 10 mm/s, then
        // falls to ~1.32 N at 100 mm/s — still above the 1 mm/s value (and
        // the v → ∞ limit, ~1.30 N, is above it too). The dynamic term
        // k·x_k grows with velocity faster than f_s(δ_r) shrinks with the
        // (only ~11 %) smaller rupture depth. The work to rupture follows the
        // same pattern. This test records what the model does.
        let m = bundled();
        let r: Vec<RuptureEvent> = [1.0, 10.0, 100.0]
            .iter()
            .map(|&v| simulate(&m, v, 30.0).unwrap().rupture.unwrap())
            .collect();
        let f: Vec<f64> = r.iter().map(|r| r.force_n).collect();
        assert!(f[1] > f[0], "{f:?}");
        assert!(f[2] < f[1], "{f:?}");
        assert!(f[2] > f[0], "{f:?}");
        assert!(
            (f[0] - 1.2828).abs() < 1e-3
                && (f[1] - 1.3590).abs() < 1e-3
                && (f[2] - 1.3196).abs() < 1e-3,
            "{f:?}"
        );
        let w: Vec<f64> = r.iter().map(|r| r.work_mj).collect();
        assert!(w[1] > w[0] && w[2] < w[1] && w[2] < w[0], "{w:?}");
    }

    #[test]
    fn documented_deformation_force_at_equal_depth_rises_with_velocity() {
        // The paper (Fig. 8) says the deformation-phase force is higher for
        // the lower velocity. At equal depth, eq. (9) gives the opposite:
        // k·vτ(1 − e^(−x/vτ)) increases with v. The paper's statement holds
        // only for the peak (rupture) force if rupture came much earlier.
        let m = no_rupture(bundled());
        for &x in &[2.0, 5.0, 8.0] {
            let slow = simulate(&m, 10.0, x).unwrap().final_force_n;
            let fast = simulate(&m, 100.0, x).unwrap().final_force_n;
            assert!(fast > slow, "{x} mm: {fast} vs {slow}");
        }
    }

    #[test]
    fn no_rupture_before_a_shallow_final_depth() {
        let m = bundled();
        let s = simulate(&m, 10.0, 3.0).unwrap();
        assert!(s.rupture.is_none());
        let row = s.summary();
        assert_eq!(row.rupture_depth_mm, None);
        assert!((row.final_force_n - m.deformation.fn_closed_form(3.0, 10.0)).abs() < 1e-6);
        let j = serde_json::to_value(&row).unwrap();
        assert!(j["rupture_force_n"].is_null());
    }

    #[test]
    fn bad_inputs_are_errors() {
        let m = bundled();
        let velocity = |v: f64| match simulate(&m, v, 10.0) {
            Err(SimError::VelocityNotPositive { velocity_mm_s }) => {
                velocity_mm_s.to_bits() == v.to_bits()
            }
            _ => false,
        };
        assert!(velocity(0.0) && velocity(-1.0) && velocity(f64::NAN));
        assert!(matches!(
            simulate(&m, 10.0, 0.0),
            Err(SimError::DepthNotPositive { depth_mm: 0.0 })
        ));
        assert_eq!(
            simulate(&m, 10.0, -2.5).unwrap_err().to_string(),
            "invalid simulation input: depth must be positive, got -2.5 mm"
        );
        // Without feed-forward and with a weak velocity loop the needle
        // stalls against the tissue: a clear error, not a hang.
        let mut m = no_rupture(m);
        m.actuator.feedforward = Feedforward::None;
        m.actuator.time_constant_s = 1.0;
        let e = simulate(&m, 1.0, 30.0).unwrap_err();
        assert!(matches!(e, SimError::DidNotReachDepth { .. }), "{e}");
    }

    #[test]
    fn json_report_has_the_keys() {
        let m = bundled();
        let sims = simulate_many(&m, &[4.0, 100.0], 30.0).unwrap();
        let j = report_json(&m, &sims);
        assert_eq!(j["model"]["insertion"]["ck_n"], 0.7);
        let r = &j["results"][1];
        for key in [
            "velocity_mm_s",
            "rupture_depth_mm",
            "rupture_force_n",
            "rupture_time_s",
            "work_to_rupture_mj",
            "saturation_velocity_mm_s",
            "final_force_n",
        ] {
            assert!(r[key].is_number(), "{key}: {r}");
        }
        assert_eq!(r["velocity_mm_s"], 100.0);
    }

    #[test]
    fn csv_export_has_the_columns() {
        let m = bundled();
        let s = simulate(&m, 100.0, 20.0).unwrap();
        let csv = s.curves.to_csv_string();
        let mut lines = csv.lines();
        assert_eq!(
            lines.next().unwrap(),
            "t_s,x_mm,v_mm_s,force_n,friction_n,control_n,phase"
        );
        let n = lines.clone().count();
        assert_eq!(n, s.curves.len());
        assert!(
            csv.contains(",approach\n")
                && csv.contains(",deformation\n")
                && csv.contains(",insertion\n")
        );
        // Monotone time.
        assert!(s.curves.t_s.windows(2).all(|w| w[1] >= w[0]));
    }
}
