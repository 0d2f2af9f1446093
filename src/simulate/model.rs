//! The needle–tissue model file (TOML): types, units, loading and validation.
//!
//! Units used throughout the simulator: length in mm, time in s, force in N,
//! velocity in mm/s, energy in mJ (1 N·mm = 1 mJ), mass in kg. Each field
//! below names its unit; the model file keys carry the unit in their names.
//!
//! Loading deserialises the parsed TOML table with serde (unknown keys are
//! rejected: they are usually typos of a unit suffix), then checks the ranges
//! the types cannot express. Every error names the full dotted key, e.g.
//! "models/x.toml: missing key `deformation.tau_s_s`" or
//! "models/x.toml: `insertion.sigma_n_per_mm` must be positive". The types
//! also serialise, so that a model can be echoed as JSON.

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize};
use std::path::Path;
use toml::{Table, Value};

/// Errors of loading a model file. Every variant names the source (file
/// path or the name given to [`Model::from_toml_str`]) and the dotted key.
#[derive(Debug, thiserror::Error)]
// The variant docs say what each field is; the field names carry the units.
#[allow(missing_docs)]
pub enum ModelError {
    /// The file could not be read.
    #[error("{path}: cannot read model file: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid TOML.
    #[error("{source_name}: not valid TOML: {message}")]
    Parse {
        source_name: String,
        message: String,
    },
    /// A required key is absent.
    #[error("{source_name}: missing key `{key}`")]
    Missing { source_name: String, key: String },
    /// A key has the wrong type or an unusable value.
    #[error("{source_name}: `{key}` {reason}")]
    Invalid {
        source_name: String,
        key: String,
        reason: String,
    },
    /// A key the model does not know (probably a typo).
    #[error("{source_name}: unknown key `{key}`")]
    Unknown { source_name: String, key: String },
}

/// The whole model: needle, actuator, tissue (deformation and insertion
/// phases), rupture criterion, integration and output settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Model {
    /// Free-text name of the model (no unit).
    pub name: String,
    /// The needle.
    pub needle: Needle,
    /// The actuator that moves the needle (mass and velocity control).
    pub actuator: Actuator,
    /// Deformation phase (modified Kelvin–Voigt, paper eqs. (2)–(9), Table 1).
    pub deformation: Deformation,
    /// Insertion phase (Dahl friction, cutting, damping; eqs. (10)–(12),
    /// (18), Table 2).
    pub insertion: Insertion,
    /// Rupture criterion (when the deformation phase ends).
    pub rupture: Rupture,
    /// Integrator tolerances.
    pub integration: Integration,
    /// Sampling of the output curves.
    pub output: Output,
}

/// Needle geometry (descriptive; the force laws do not use it directly).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Needle {
    /// Tip type, e.g. "bevel" (no unit).
    pub tip: String,
    /// Outer diameter, mm.
    pub diameter_mm: f64,
}

/// How the actuator's feed-forward term is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Feedforward {
    /// The modelled tissue force from the current state (f_s(x) + k·x_k in
    /// the deformation phase, eq. (21) in the insertion phase): exact
    /// cancellation; equals eq. (20) whenever the velocity has been constant
    /// since contact.
    State,
    /// The paper's eqs. (20)–(21) literally: eq. (20) uses the closed form
    /// (9) with the commanded velocity.
    Paper,
    /// No feed-forward: velocity loop only.
    None,
}

/// The actuator: `f_u = f_ff + m·(v_cmd − ẋ)/τ_a`, `m·ẍ = f_u − F`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Actuator {
    /// Total moving mass m (needle + carriage), kg.
    pub moving_mass_kg: f64,
    /// Time constant τ_a of the velocity loop, s.
    pub time_constant_s: f64,
    /// Distance from the needle tip at rest to the tissue surface, mm.
    pub standoff_mm: f64,
    /// Feed-forward of the switched control (20)–(22).
    pub feedforward: Feedforward,
}

/// Deformation phase parameters (Table 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Deformation {
    /// Coefficients c_i of the static force f_s(x) = Σ c_i·x^i, x in mm,
    /// c_i in N/mm^i (c_0 in N).
    #[serde(deserialize_with = "numbers")]
    pub fs_poly_n: Vec<f64>,
    /// Stiffness k of the Maxwell spring of the Kelvin–Voigt element, N/mm.
    pub k_n_per_mm: f64,
    /// Relaxation time τ_s = b/k, s.
    pub tau_s_s: f64,
}

impl Deformation {
    /// Static force f_s(x) in N at depth x (mm) below the surface.
    pub fn fs(&self, x_mm: f64) -> f64 {
        self.fs_poly_n
            .iter()
            .rev()
            .fold(0.0, |acc, c| acc * x_mm + c)
    }

    /// ∫_0^x f_s(s) ds in mJ (N·mm): the elastic energy stored in the static
    /// (path-independent) branch.
    pub fn fs_integral(&self, x_mm: f64) -> f64 {
        self.fs_poly_n
            .iter()
            .enumerate()
            .rev()
            .fold(0.0, |acc, (i, c)| acc * x_mm + c / (i as f64 + 1.0))
            * x_mm
    }

    /// The closed form (9) at constant velocity v (mm/s), x in mm, force in N.
    pub fn fn_closed_form(&self, x_mm: f64, v_mm_s: f64) -> f64 {
        let vt = v_mm_s * self.tau_s_s;
        self.fs(x_mm) + self.k_n_per_mm * vt * (-(-x_mm / vt).exp_m1())
    }
}

/// Insertion phase parameters (Table 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Insertion {
    /// Dahl friction limit D_p, N.
    pub dp_n: f64,
    /// Dahl slope σ = df_f/dx at f_f = 0, N/mm.
    pub sigma_n_per_mm: f64,
    /// Damping coefficient b_s, N·s/m (= 1e-3 N·s/mm).
    pub bs_n_s_per_m: f64,
    /// Cutting force c_k, N.
    pub ck_n: f64,
}

impl Insertion {
    /// b_s in N·s/mm (the simulator's velocity unit is mm/s).
    pub fn bs_n_s_per_mm(&self) -> f64 {
        self.bs_n_s_per_m * 1e-3
    }
}

/// Which rupture criterion ends the deformation phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Criterion {
    /// Energy reaches a critical value (see [`EnergyCriterion`]).
    Energy,
    /// Needle force reaches a threshold.
    Force,
    /// Rupture depth interpolated from measured points.
    Points,
}

/// Which energy the `energy` criterion compares with its critical value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EnergyMeasure {
    /// Recoverable elastic energy stored in the tissue model:
    /// ∫_0^x f_s ds + ½·k·x_k² (static branch plus Maxwell spring; the
    /// damper's dissipation is excluded).
    Stored,
    /// Total work done on the tissue since contact, ∫ f_n dx (includes the
    /// energy dissipated in the damper).
    Work,
}

/// Parameters of the `energy` criterion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnergyCriterion {
    /// Which energy is compared.
    pub measure: EnergyMeasure,
    /// Critical energy, mJ.
    pub critical_energy_mj: f64,
}

/// Parameters of the `force` criterion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceCriterion {
    /// Critical needle force, N.
    pub critical_force_n: f64,
}

/// Parameters of the `points` criterion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointsCriterion {
    /// Velocities of the measured rupture points, mm/s, strictly increasing.
    #[serde(deserialize_with = "numbers")]
    pub velocity_mm_s: Vec<f64>,
    /// Measured rupture depths below the surface at those velocities, mm.
    #[serde(deserialize_with = "numbers")]
    pub depth_mm: Vec<f64>,
}

/// The rupture section: the selected criterion and the parameter tables
/// (only the selected one is required).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rupture {
    /// The criterion in use.
    pub criterion: Criterion,
    /// `[rupture.energy]`.
    pub energy: Option<EnergyCriterion>,
    /// `[rupture.force]`.
    pub force: Option<ForceCriterion>,
    /// `[rupture.points]`.
    pub points: Option<PointsCriterion>,
}

/// Integrator settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Integration {
    /// Relative tolerance (dimensionless).
    pub rtol: f64,
    /// Absolute tolerance, applied to each state in its own unit
    /// (mm, mm/s, N, mm, mJ).
    pub atol: f64,
    /// Largest step, s.
    pub max_step_s: f64,
    /// Event (contact, rupture, final depth) time tolerance, s.
    pub event_tol_s: f64,
}

/// Output sampling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// Curve sample spacing in depth at the commanded velocity, mm (the
    /// sampling interval in time is `sample_dx_mm / v`).
    pub sample_dx_mm: f64,
}

// ---------------------------------------------------------------------------
// Loading.

/// Deserialises a list of numbers (integers accepted), naming a bad element
/// by its index: toml's own sequence errors do not say which element failed.
/// The `[i] ` prefix is read back by [`ModelError::from_toml`].
fn numbers<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<f64>, D::Error> {
    let values = Vec::<Value>::deserialize(deserializer)?;
    values
        .iter()
        .enumerate()
        .map(|(i, v)| match v {
            Value::Float(x) => Ok(*x),
            Value::Integer(n) => Ok(*n as f64),
            _ => Err(D::Error::custom(format_args!("[{i}] must be a number"))),
        })
        .collect()
}

/// `prefix.key`, or `key` at the top level.
fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// The text between `start` and the next backtick, if `message` begins with `start`.
fn quoted_after<'m>(message: &'m str, start: &str) -> Option<&'m str> {
    message.strip_prefix(start)?.split('`').next()
}

/// What a value of the wrong type must be instead, from the `expected` part of
/// serde's "invalid type" message.
fn expected_kind(message: &str) -> String {
    let expected = message.rsplit(", expected ").next().unwrap_or("");
    let kind = if expected.starts_with("f64") {
        "a number"
    } else if expected.contains("string") || expected.contains("variant") {
        "a string"
    } else if expected.starts_with("struct") {
        "a table"
    } else if expected == "a sequence" {
        "an array of numbers"
    } else {
        return message.to_string();
    };
    format!("must be {kind}")
}

impl ModelError {
    /// A serde error of deserialising the parsed table, named by its dotted key.
    fn from_toml(source_name: &str, error: &toml::de::Error) -> ModelError {
        let source_name = source_name.to_string();
        let message = error.message();
        // toml keeps the path of the failing value private; its Display, given no source
        // text (a `Table` was deserialised, not text), appends it as "in `a.b`".
        let shown = error.to_string();
        let path = shown
            .strip_prefix(message)
            .and_then(|rest| rest.trim().strip_prefix("in `"))
            .and_then(|rest| rest.strip_suffix('`'))
            .unwrap_or("");
        if let Some(field) = quoted_after(message, "missing field `") {
            return ModelError::Missing {
                source_name,
                key: join(path, field),
            };
        }
        if let Some(field) = quoted_after(message, "unknown field `") {
            return ModelError::Unknown {
                source_name,
                key: join(path, field),
            };
        }
        let (key, reason) = if let Some(value) = quoted_after(message, "unknown variant `") {
            let expected = message.split(", expected ").nth(1).unwrap_or("");
            let expected = expected.replace('`', "\"");
            (
                path.to_string(),
                format!("is \"{value}\"; expected {expected}"),
            )
        } else if message.starts_with("invalid type: ") {
            (path.to_string(), expected_kind(message))
        } else if let Some((index, reason)) = message
            .strip_prefix('[')
            .and_then(|rest| rest.split_once("] "))
        {
            (format!("{path}[{index}]"), reason.to_string())
        } else {
            (path.to_string(), message.to_string())
        };
        ModelError::Invalid {
            source_name,
            key,
            reason,
        }
    }
}

/// What a number of the model must be.
#[derive(Clone, Copy)]
enum Range {
    Positive,
    NonNegative,
}

/// The first number outside its range: its dotted key and why.
fn check_range(checks: &[(&str, f64, Range)]) -> Result<(), (String, String)> {
    for &(key, x, range) in checks {
        let reason = if !x.is_finite() {
            "must be finite"
        } else {
            match range {
                Range::Positive if x <= 0.0 => "must be positive",
                Range::NonNegative if x < 0.0 => "must not be negative",
                _ => continue,
            }
        };
        return Err((key.to_string(), reason.to_string()));
    }
    Ok(())
}

/// Every element of a list finite (the list's own range is checked by its caller).
fn check_finite(key: &str, xs: &[f64]) -> Result<(), (String, String)> {
    match xs.iter().position(|x| !x.is_finite()) {
        Some(i) => Err((format!("{key}[{i}]"), "must be finite".to_string())),
        None => Ok(()),
    }
}

/// The static force must be a non-negative number at depths `i · FS_CHECK_STEP_MM` for
/// these `i`: 0 to 100 mm.
const FS_CHECK_STEPS: std::ops::RangeInclusive<u32> = 0..=1000;
/// Spacing of the depths the static force is checked at, mm.
const FS_CHECK_STEP_MM: f64 = 0.1;

impl Deformation {
    fn validate(&self) -> Result<(), (String, String)> {
        let key = "deformation.fs_poly_n";
        check_finite(key, &self.fs_poly_n)?;
        if self.fs_poly_n.is_empty() {
            return Err((key.into(), "must have at least one coefficient".into()));
        }
        check_range(&[
            (
                "deformation.k_n_per_mm",
                self.k_n_per_mm,
                Range::NonNegative,
            ),
            ("deformation.tau_s_s", self.tau_s_s, Range::Positive),
        ])?;
        // f_s must not push the needle out of the tissue on the range used, and must be a
        // number there: finite coefficients can still overflow (1e308·x at x > 1.8 mm).
        for i in FS_CHECK_STEPS {
            let x = i as f64 * FS_CHECK_STEP_MM;
            let f = self.fs(x);
            if !f.is_finite() {
                let reason = format!("gives a static force f_s({x:.1} mm) too large for a number");
                return Err((key.into(), reason));
            }
            if f < 0.0 {
                let reason = format!("gives a negative static force f_s({x:.1} mm) = {f:.4} N");
                return Err((key.into(), reason));
            }
        }
        Ok(())
    }
}

impl PointsCriterion {
    fn validate(&self) -> Result<(), (String, String)> {
        let (v_key, d_key) = ("rupture.points.velocity_mm_s", "rupture.points.depth_mm");
        check_finite(v_key, &self.velocity_mm_s)?;
        check_finite(d_key, &self.depth_mm)?;
        let problem = |key: &str, reason: &str| Err((key.to_string(), reason.to_string()));
        if self.velocity_mm_s.is_empty() {
            return problem(v_key, "must not be empty");
        }
        if self.velocity_mm_s.len() != self.depth_mm.len() {
            let reason = format!(
                "has {} entries but `{v_key}` has {}",
                self.depth_mm.len(),
                self.velocity_mm_s.len()
            );
            return problem(d_key, &reason);
        }
        if self.velocity_mm_s.iter().any(|v| *v <= 0.0) {
            return problem(v_key, "must be positive");
        }
        if self.velocity_mm_s.windows(2).any(|w| w[1] <= w[0]) {
            return problem(v_key, "must be strictly increasing");
        }
        if self.depth_mm.iter().any(|d| *d <= 0.0) {
            return problem(d_key, "must be positive");
        }
        Ok(())
    }
}

impl Rupture {
    /// `Err(None)`: the selected criterion's table is missing.
    fn validate(&self) -> Result<(), Option<(String, String)>> {
        if let Some(e) = &self.energy {
            let c = e.critical_energy_mj;
            check_range(&[("rupture.energy.critical_energy_mj", c, Range::Positive)])?;
        }
        if let Some(f) = &self.force {
            let c = f.critical_force_n;
            check_range(&[("rupture.force.critical_force_n", c, Range::Positive)])?;
        }
        if let Some(p) = &self.points {
            p.validate()?;
        }
        let selected_present = match self.criterion {
            Criterion::Energy => self.energy.is_some(),
            Criterion::Force => self.force.is_some(),
            Criterion::Points => self.points.is_some(),
        };
        if selected_present {
            Ok(())
        } else {
            Err(None)
        }
    }
}

/// The smallest relative tolerance the integrator can meet (round-off).
const MIN_RTOL: f64 = 1e-14;

impl Model {
    /// Load and validate a model file.
    pub fn load(path: impl AsRef<Path>) -> Result<Model, ModelError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
            path: name.clone(),
            source,
        })?;
        Model::from_toml_str(&text, &name)
    }

    /// Parse and validate model text; `source_name` appears in errors.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Model, ModelError> {
        let root: Table = text
            .parse()
            .map_err(|e: toml::de::Error| ModelError::Parse {
                source_name: source_name.to_string(),
                message: e.to_string().trim().to_string(),
            })?;
        let model = Model::deserialize(Value::Table(root))
            .map_err(|e| ModelError::from_toml(source_name, &e))?;
        model.validate().map_err(|problem| match problem {
            Some((key, reason)) => ModelError::Invalid {
                source_name: source_name.to_string(),
                key,
                reason,
            },
            None => ModelError::Missing {
                source_name: source_name.to_string(),
                key: format!("rupture.{}", model.rupture.criterion.key()),
            },
        })?;
        Ok(model)
    }

    /// The ranges the types cannot express. `Err(None)`: the selected rupture
    /// criterion has no table.
    fn validate(&self) -> Result<(), Option<(String, String)>> {
        let (a, i) = (&self.actuator, &self.integration);
        check_range(&[
            (
                "needle.diameter_mm",
                self.needle.diameter_mm,
                Range::Positive,
            ),
            ("actuator.moving_mass_kg", a.moving_mass_kg, Range::Positive),
            (
                "actuator.time_constant_s",
                a.time_constant_s,
                Range::Positive,
            ),
            ("actuator.standoff_mm", a.standoff_mm, Range::NonNegative),
        ])?;
        self.deformation.validate()?;
        let n = &self.insertion;
        check_range(&[
            ("insertion.dp_n", n.dp_n, Range::Positive),
            (
                "insertion.sigma_n_per_mm",
                n.sigma_n_per_mm,
                Range::Positive,
            ),
            ("insertion.bs_n_s_per_m", n.bs_n_s_per_m, Range::NonNegative),
            ("insertion.ck_n", n.ck_n, Range::NonNegative),
        ])?;
        self.rupture.validate()?;
        check_range(&[
            ("integration.rtol", i.rtol, Range::Positive),
            ("integration.atol", i.atol, Range::Positive),
            ("integration.max_step_s", i.max_step_s, Range::Positive),
            ("integration.event_tol_s", i.event_tol_s, Range::Positive),
        ])?;
        if i.rtol < MIN_RTOL {
            let reason = "must be at least 1e-14 (round-off limit)";
            return Err(Some(("integration.rtol".into(), reason.into())));
        }
        let dx = self.output.sample_dx_mm;
        check_range(&[("output.sample_dx_mm", dx, Range::Positive)])?;
        Ok(())
    }
}

impl Criterion {
    /// The criterion's name in the model file, also the key of its table.
    fn key(self) -> &'static str {
        match self {
            Criterion::Energy => "energy",
            Criterion::Force => "force",
            Criterion::Points => "points",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn bundled_path() -> String {
        concat!(env!("CARGO_MANIFEST_DIR"), "/models/bevel-pig.toml").to_string()
    }

    fn bundled_text() -> String {
        std::fs::read_to_string(bundled_path()).unwrap()
    }

    #[test]
    fn bundled_model_loads_with_paper_values() {
        let m = Model::load(bundled_path()).unwrap();
        assert_eq!(m.deformation.fs_poly_n, vec![0.0, 0.0114, 0.0115]);
        assert_eq!(m.deformation.k_n_per_mm, 0.0375);
        assert_eq!(m.deformation.tau_s_s, 0.5);
        assert_eq!(m.insertion.dp_n, 5.0);
        assert_eq!(m.insertion.sigma_n_per_mm, 0.5);
        assert_eq!(m.insertion.bs_n_s_per_m, 3.0);
        assert_eq!(m.insertion.ck_n, 0.7);
        assert_eq!(m.needle.tip, "bevel");
        assert_eq!(m.needle.diameter_mm, 2.10);
        assert_eq!(m.rupture.criterion, Criterion::Energy);
        // f_s(10 mm) = 1.15 + 0.114 N.
        assert!((m.deformation.fs(10.0) - 1.264).abs() < 1e-12);
        // ∫_0^10 f_s = 0.0115·1000/3 + 0.0114·100/2 mJ.
        assert!((m.deformation.fs_integral(10.0) - (11.5 / 3.0 + 0.57)).abs() < 1e-12);
        // b_s read per metre: 0.3 N at 100 mm/s.
        assert!((m.insertion.bs_n_s_per_mm() * 100.0 - 0.3).abs() < 1e-12);
        // The model serialises (for `--json`).
        let j = serde_json::to_value(&m).unwrap();
        assert_eq!(j["deformation"]["tau_s_s"], 0.5);
    }

    fn err_of(text: &str) -> String {
        Model::from_toml_str(text, "models/x.toml")
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn missing_key_is_named() {
        let text = bundled_text().replace("tau_s_s = 0.5", "");
        assert_eq!(
            err_of(&text),
            "models/x.toml: missing key `deformation.tau_s_s`"
        );
        let text = bundled_text().replace("[integration]", "[integrationx]");
        assert!(
            err_of(&text).contains("unknown key `integrationx`"),
            "{}",
            err_of(&text)
        );
    }

    #[test]
    fn negative_parameter_is_named() {
        let text = bundled_text().replace("sigma_n_per_mm = 0.5", "sigma_n_per_mm = -0.5");
        assert_eq!(
            err_of(&text),
            "models/x.toml: `insertion.sigma_n_per_mm` must be positive"
        );
        let text = bundled_text().replace("ck_n = 0.7", "ck_n = -1");
        assert_eq!(
            err_of(&text),
            "models/x.toml: `insertion.ck_n` must not be negative"
        );
    }

    #[test]
    fn malformed_values_are_named() {
        let text = bundled_text().replace("k_n_per_mm = 0.0375", "k_n_per_mm = \"0.0375\"");
        assert_eq!(
            err_of(&text),
            "models/x.toml: `deformation.k_n_per_mm` must be a number"
        );
        let text = bundled_text().replace(
            "fs_poly_n = [0.0, 0.0114, 0.0115]",
            "fs_poly_n = [0.0, \"a\"]",
        );
        assert_eq!(
            err_of(&text),
            "models/x.toml: `deformation.fs_poly_n[1]` must be a number"
        );
        let text = bundled_text().replace(
            "fs_poly_n = [0.0, 0.0114, 0.0115]",
            "fs_poly_n = [0.0, -0.0114]",
        );
        assert!(err_of(&text).contains("`deformation.fs_poly_n` gives a negative static force"));
        // The input tests/fuzz.rs (toml_model_static_force) found: f_s(1.8 mm) = ∞ was accepted.
        let text = bundled_text().replace(
            "fs_poly_n = [0.0, 0.0114, 0.0115]",
            "fs_poly_n = [0.0, 1e308]",
        );
        assert_eq!(
            err_of(&text),
            "models/x.toml: `deformation.fs_poly_n` gives a static force f_s(1.8 mm) too large \
             for a number"
        );
        let e = err_of("name = \"x\"\n[needle\n");
        assert!(e.starts_with("models/x.toml: not valid TOML"), "{e}");
    }

    #[test]
    fn unknown_criterion_and_missing_criterion_table() {
        let text = bundled_text().replace("criterion = \"energy\"", "criterion = \"stress\"");
        assert_eq!(
            err_of(&text),
            "models/x.toml: `rupture.criterion` is \"stress\"; expected one of \"energy\", \"force\", \"points\""
        );
        let text = bundled_text().replace("criterion = \"energy\"", "criterion = \"points\"");
        // The bundled file carries a [rupture.points] example, so this loads...
        assert!(Model::from_toml_str(&text, "x").is_ok());
        // ...but without the table the key is reported missing.
        let cut = text.find("[rupture.points]").unwrap();
        let end = text[cut..].find("[integration]").unwrap() + cut;
        let text = format!("{}{}", &text[..cut], &text[end..]);
        assert_eq!(err_of(&text), "models/x.toml: missing key `rupture.points`");
    }

    #[test]
    fn unknown_key_is_named() {
        let text = bundled_text().replace("dp_n = 5.0", "dp_n = 5.0\ndp = 5.0");
        assert_eq!(err_of(&text), "models/x.toml: unknown key `insertion.dp`");
    }

    #[test]
    fn unknown_keys_are_named_at_every_level() {
        let text = format!("colour = \"red\"\n{}", bundled_text());
        assert_eq!(err_of(&text), "models/x.toml: unknown key `colour`");
        let text = bundled_text().replace("measure = \"stored\"", "measure = \"stored\"\nunit = 1");
        assert_eq!(
            err_of(&text),
            "models/x.toml: unknown key `rupture.energy.unit`"
        );
    }

    /// The bundled model with `from` replaced by `to` fails with `expected` (after the source).
    fn assert_edit_fails(from: &str, to: &str, expected: &str) {
        let text = bundled_text().replace(from, to);
        assert_ne!(text, bundled_text(), "the bundled model has {from}");
        assert_eq!(err_of(&text), format!("models/x.toml: {expected}"));
    }

    #[test]
    fn wrong_types_are_named() {
        let cases = [
            (
                "tip = \"bevel\"",
                "tip = 3",
                "`needle.tip` must be a string",
            ),
            (
                "feedforward = \"state\"",
                "feedforward = 1",
                "`actuator.feedforward` must be a string",
            ),
            (
                // Before [needle] the root table holds `name`, so `needle = 1` lands there.
                "[needle]",
                "needle = 1\n[needlex]",
                "`needle` must be a table",
            ),
            (
                "depth_mm = [10.0, 9.7, 8.9]",
                "depth_mm = 9.7",
                "`rupture.points.depth_mm` must be an array of numbers",
            ),
        ];
        for (from, to, expected) in cases {
            assert_edit_fails(from, to, expected);
        }
        // Integers are numbers.
        let text = bundled_text().replace("dp_n = 5.0", "dp_n = 5");
        let m = Model::from_toml_str(&text, "x").unwrap();
        assert_eq!(m.insertion.dp_n, 5.0);
    }

    #[test]
    fn out_of_range_values_are_named() {
        let cases = [
            (
                "standoff_mm = 10.0",
                "standoff_mm = -1",
                "`actuator.standoff_mm` must not be negative",
            ),
            (
                "tau_s_s = 0.5",
                "tau_s_s = 0",
                "`deformation.tau_s_s` must be positive",
            ),
            (
                "dp_n = 5.0",
                "dp_n = inf",
                "`insertion.dp_n` must be finite",
            ),
            (
                "rtol = 1e-10",
                "rtol = nan",
                "`integration.rtol` must be finite",
            ),
            (
                "rtol = 1e-10",
                "rtol = 1e-15",
                "`integration.rtol` must be at least 1e-14 (round-off limit)",
            ),
            (
                "sample_dx_mm = 0.1",
                "sample_dx_mm = -0.1",
                "`output.sample_dx_mm` must be positive",
            ),
            (
                "critical_force_n = 1.283",
                "critical_force_n = 0",
                "`rupture.force.critical_force_n` must be positive",
            ),
            (
                "depth_mm = [10.0, 9.7, 8.9]",
                "depth_mm = [10.0, -inf, 8.9]",
                "`rupture.points.depth_mm[1]` must be finite",
            ),
            (
                "fs_poly_n = [0.0, 0.0114, 0.0115]",
                "fs_poly_n = []",
                "`deformation.fs_poly_n` must have at least one coefficient",
            ),
        ];
        for (from, to, expected) in cases {
            assert_edit_fails(from, to, expected);
        }
    }

    #[test]
    fn points_must_match_and_increase() {
        let base = bundled_text();
        let start = base.find("velocity_mm_s = [").unwrap();
        let line_end = base[start..].find('\n').unwrap() + start;
        let text = format!(
            "{}velocity_mm_s = [10.0, 1.0, 100.0]{}",
            &base[..start],
            &base[line_end..]
        );
        assert_eq!(
            err_of(&text),
            "models/x.toml: `rupture.points.velocity_mm_s` must be strictly increasing"
        );
        let text = format!(
            "{}velocity_mm_s = [1.0, 100.0]{}",
            &base[..start],
            &base[line_end..]
        );
        assert!(
            err_of(&text).contains("`rupture.points.depth_mm` has 3 entries"),
            "{}",
            err_of(&text)
        );
    }

    #[test]
    fn missing_file_names_the_path() {
        let e = Model::load("/nonexistent/models/y.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("/nonexistent/models/y.toml: cannot read model file"),
            "{e}"
        );
    }
}
