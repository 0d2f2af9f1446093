//! The orifice binary: parse the command line, run the command, map the outcome to an exit code.

mod cli;

use cli::Command;
use orifice::commands::out_folder::OutFolderError;
use orifice::commands::resume::ResumeError;
use orifice::commands::{fit, measure};
use std::io::{IsTerminal, Write};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

const OK: u8 = 0;
const FAILED: u8 = 1;
const USAGE: u8 = 2;
/// 128 + SIGINT, as shells report a process ended by Ctrl-C.
const INTERRUPTED: u8 = 130;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let cli = cli::parse();
    let code = match cli.command {
        Command::Measure(a) => run_measure(a, args),
        Command::Report(a) => run_report(a),
        Command::Fit(a) => run_fit(a),
        Command::Synth(a) => run_synth(a),
        Command::Evaluate(a) => run_evaluate(a),
        Command::Table(a) => run_table(a),
        Command::Simulate(a) => run_simulate(a),
        Command::Calibrate(a) => run_calibrate(a),
        Command::Crosscheck(a) => run_crosscheck(a),
        Command::FractureWork(a) => run_fracture_work(a),
        Command::Toughness(a) => run_toughness(a),
    };
    ExitCode::from(code)
}

fn fail(code: u8, msg: impl std::fmt::Display) -> u8 {
    eprintln!("orifice: error: {msg}");
    code
}

fn run_measure(args: cli::MeasureArgs, command_line: Vec<String>) -> u8 {
    let opts = match args.into_options(command_line) {
        Ok(o) => o,
        Err(e) => return fail(USAGE, e),
    };
    watch_for_interrupts(&opts.stop);
    let bar = TerminalProgress::new();
    match measure::run(&opts, &bar) {
        Ok(report) => {
            for w in &report.warnings {
                eprintln!("orifice: warning: {w}");
            }
            print!("{}", measure::summary(&report));
            if report.count(orifice::Status::Error) > 0 {
                FAILED
            } else {
                OK
            }
        }
        Err(
            e @ (measure::MeasureError::Config(_)
            | measure::MeasureError::NothingToMeasure(_)
            | measure::MeasureError::Resume(
                ResumeError::Complete { .. } | ResumeError::Mismatch { .. },
            )
            | measure::MeasureError::Decisions(_)
            | measure::MeasureError::DecisionsDoNotFit { .. }
            | measure::MeasureError::RoiFile(_)
            | measure::MeasureError::RoiMatchesNoFrame { .. }
            | measure::MeasureError::DuplicateRoi { .. }
            | measure::MeasureError::RoiFit { .. }
            | measure::MeasureError::OutFolder(
                OutFolderError::HoldsRun { .. } | OutFolderError::Locked { .. },
            )),
        ) => fail(USAGE, e),
        Err(e @ measure::MeasureError::Interrupted { .. }) => fail(INTERRUPTED, e),
        Err(e) => fail(FAILED, e),
    }
}

/// The first SIGINT, SIGTERM or SIGHUP asks the batch to stop: the frames in flight finish and
/// everything is saved. A second one ends the process at once (`--resume` cleans up after it).
fn watch_for_interrupts(stop: &Arc<AtomicBool>) {
    let stop = Arc::clone(stop);
    let installed = ctrlc::set_handler(move || {
        if stop.swap(true, Ordering::SeqCst) {
            std::process::exit(i32::from(INTERRUPTED));
        }
        eprintln!(
            "\norifice: interrupted: finishing the frames in flight and saving (interrupt again \
             to stop at once)"
        );
    });
    if let Err(e) = installed {
        eprintln!("orifice: warning: cannot catch interrupts ({e}); Ctrl-C loses unsaved rows");
    }
}

fn run_fit(args: cli::FitArgs) -> u8 {
    let method = match args.method.method() {
        Ok(m) => m,
        Err(e) => return fail(USAGE, e),
    };
    match fit::run(&args.points, method) {
        Err(e @ (fit::FitCommandError::Input { .. } | fit::FitCommandError::Roi(_))) => {
            fail(USAGE, e)
        }
        Ok(report) => {
            if args.json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&report).expect("serialisable")
                );
            } else {
                print!("{}", report.to_text());
            }
            OK
        }
        Err(e) => fail(FAILED, e),
    }
}

fn run_synth(args: cli::SynthArgs) -> u8 {
    use orifice::commands::synth::{self, SynthCommandOptions, SynthSet};
    let set = if args.micrometer {
        SynthSet::MicrometerSlides
    } else {
        SynthSet::Frames(orifice::synth::SynthOptions {
            hard: args.hard,
            bright_hole: args.bright,
            jpeg_quality: args.jpeg_quality,
            width: args.size.map(|s| s.0),
            height: args.size.map(|s| s.1),
            irregular: args.irregular,
            tight: args.tight,
            small: args.small,
        })
    };
    let opts = SynthCommandOptions {
        out_dir: args.out_dir,
        count: args.count,
        seed: args.seed,
        set,
    };
    match synth::run(&opts) {
        Ok(written) => {
            println!("{}", written.to_text(&opts));
            OK
        }
        Err(e) => fail(FAILED, e),
    }
}

fn run_evaluate(args: cli::EvaluateArgs) -> u8 {
    use orifice::commands::evaluate::{self, EvaluateOptions};
    let opts = EvaluateOptions {
        measurements: args.measurements,
        truth: args.truth,
    };
    let evaluation = match evaluate::run(&opts) {
        Ok(e) => e,
        Err(e) => return fail(USAGE, e),
    };
    let unmatched = evaluation.unmatched;
    if unmatched > 0 {
        eprintln!("orifice: warning: {unmatched} truth row(s) have no measurement with the same `file`; they count as errors");
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&evaluation.report).expect("serialisable")
        );
    } else {
        let title = opts.measurements.display().to_string();
        print!("{}", evaluation.report.summary.to_text(&title));
    }
    let _ = std::io::stdout().flush();
    OK
}

fn run_report(args: cli::ReportArgs) -> u8 {
    use orifice::commands::report::{self, ReportError};
    match report::run(&report::ReportOptions {
        out_dir: args.out_dir,
    }) {
        Ok(w) => {
            for warning in &w.warnings {
                eprintln!("orifice: warning: {warning}");
            }
            println!(
                "{}: {} card(s), {:.1} MB",
                w.path.display(),
                w.rows,
                w.bytes as f64 / 1e6
            );
            OK
        }
        Err(e @ (ReportError::NotARun(_) | ReportError::Input { .. })) => fail(USAGE, e),
        Err(e) => fail(FAILED, e),
    }
}

fn run_table(args: cli::TableArgs) -> u8 {
    let opts = match args.into_options() {
        Ok(o) => o,
        Err(e) => return fail(USAGE, e),
    };
    match orifice::commands::table::run(&opts) {
        Ok((t, text)) => {
            for n in &t.notes {
                eprintln!("orifice: {n}");
            }
            if opts.out.is_none() {
                print!("{text}");
            }
            OK
        }
        Err(
            e @ (orifice::commands::table::TableError::Input { .. }
            | orifice::commands::table::TableError::Decisions(_)),
        ) => fail(USAGE, e),
        Err(e) => fail(FAILED, e),
    }
}

fn run_simulate(args: cli::SimulateArgs) -> u8 {
    let json = args.json;
    let opts = match args.into_options() {
        Ok(o) => o,
        Err(e) => return fail(USAGE, e),
    };
    use orifice::commands::simulate as sim;
    match sim::run(&opts) {
        Ok((model, sims)) => {
            if json {
                let doc = orifice::simulate::report_json(&model, &sims);
                println!(
                    "{}",
                    serde_json::to_string_pretty(&doc).expect("serialisable")
                );
            } else {
                print!("{}", sim::to_text(&model, &sims));
            }
            OK
        }
        Err(e @ sim::SimulateError::Model(_)) => fail(USAGE, e),
        // The model file's sampling does not fit the limit: an unusable input, named.
        Err(
            e @ sim::SimulateError::Simulation {
                source: orifice::simulate::SimError::TooManySamples { .. },
                ..
            },
        ) => fail(USAGE, format!("{}: {e}", opts.model.display())),
        Err(e) => fail(FAILED, e),
    }
}

fn run_calibrate(args: cli::CalibrateArgs) -> u8 {
    let json = args.json;
    let opts = match args.into_options() {
        Ok(o) => o,
        Err(e) => return fail(USAGE, e),
    };
    let line = TerminalLine::new();
    let outcome = orifice::commands::calibrate::run(&opts, &|m| line.show(m));
    line.clear();
    match outcome {
        Ok(report) => {
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&report).expect("serialisable")
                );
            } else {
                print!("{}", report.to_text());
            }
            if report.failed_check() {
                FAILED
            } else {
                OK
            }
        }
        Err(
            e @ (orifice::commands::calibrate::CalibrateError::File(_)
            | orifice::commands::calibrate::CalibrateError::Image { .. }),
        ) => fail(USAGE, e),
        Err(e) => fail(FAILED, e),
    }
}

fn run_crosscheck(args: cli::CrosscheckArgs) -> u8 {
    use orifice::commands::crosscheck;
    let groups = match crosscheck::read_groups(&args.input) {
        Ok(g) => g,
        Err(e) => return fail(USAGE, e),
    };
    let model = match orifice::simulate::model::Model::load(&args.model) {
        Ok(m) => m,
        Err(e) => return fail(USAGE, e),
    };
    match crosscheck::crosscheck(&groups, &model, args.depth_mm) {
        Err(e @ orifice::simulate::SimError::TooManySamples { .. }) => {
            fail(USAGE, format!("{}: {e}", args.model.display()))
        }
        Ok(c) => {
            if args.json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&c).expect("serialisable")
                );
            } else {
                print!("{}", c.to_text());
            }
            OK
        }
        Err(e) => fail(FAILED, e),
    }
}

fn run_fracture_work(args: cli::FractureWorkArgs) -> u8 {
    use orifice::commands::fracture_work as fw;
    let (p, q) = match (fw::read_curve(&args.first), fw::read_curve(&args.second)) {
        (Ok(p), Ok(q)) => (p, q),
        (Err(e), _) | (_, Err(e)) => return fail(USAGE, e),
    };
    if let Some(path) = &args.plot {
        if let Err(e) = fw::plot(&p, &q, path) {
            return fail(FAILED, e);
        }
    }
    match fw::fracture_work(&p, &q) {
        Ok(w) => {
            for warning in &w.warnings {
                eprintln!("orifice: warning: {warning}");
            }
            if args.json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&w).expect("serialisable")
                );
            } else {
                println!(
                    "fracture_work_mj {:.6}\nfirst_work_mj {:.6}\nsecond_work_mj {:.6}\ndepth_mm {}–{} ({} grid points)",
                    w.fracture_work_mj, w.first_work_mj, w.second_work_mj, w.depth_from_mm, w.depth_to_mm, w.grid_points
                );
            }
            OK
        }
        Err(e) => fail(USAGE, e),
    }
}

fn run_toughness(args: cli::ToughnessArgs) -> u8 {
    use orifice::commands::toughness::{self, ToughnessError};
    let opts = match args.into_options() {
        Ok(o) => o,
        Err(e) => return fail(USAGE, e),
    };
    match toughness::run(&opts) {
        Ok((t, text)) => {
            for n in &t.notes {
                eprintln!("orifice: note: {n}");
            }
            if opts.out.is_none() {
                print!("{text}");
            }
            OK
        }
        Err(e @ ToughnessError::Write(_)) => fail(FAILED, e),
        Err(e) => fail(USAGE, e),
    }
}

/// One status line on stderr, rewritten in place, only when stderr is a terminal (so pipes, logs
/// and tests see nothing).
struct TerminalLine {
    on: bool,
}

impl TerminalLine {
    fn new() -> Self {
        TerminalLine {
            on: std::io::stderr().is_terminal(),
        }
    }

    fn show(&self, message: &str) {
        if self.on {
            // Carriage return and erase-line: the new step replaces the last.
            eprint!("\r\x1b[Korifice: {message} …");
        }
    }

    fn clear(&self) {
        if self.on {
            eprint!("\r\x1b[K");
        }
    }
}

/// A progress bar on stderr, only when stderr is a terminal.
struct TerminalProgress {
    bar: Option<indicatif::ProgressBar>,
}

impl TerminalProgress {
    fn new() -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::hidden();
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} frames  {fps}  eta {eta}",
                )
                .expect("valid template")
                .with_key(
                    "fps",
                    |state: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                        let _ = write!(w, "{:.1} frames/s", state.per_sec());
                    },
                ),
            );
            b
        });
        TerminalProgress { bar }
    }
}

impl measure::Progress for TerminalProgress {
    fn start(&self, total: usize) {
        if let Some(b) = &self.bar {
            b.set_length(total as u64);
            b.set_draw_target(indicatif::ProgressDrawTarget::stderr());
        }
    }
    fn advance(&self, _: &orifice::Measurement) {
        if let Some(b) = &self.bar {
            b.inc(1);
        }
    }
    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
