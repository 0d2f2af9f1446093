//! The needle–tissue model file (TOML): types, units, loading and validation.
//!
//! Units used throughout the simulator: length in mm, time in s, force in N,
//! velocity in mm/s, energy in mJ (1 N·mm = 1 mJ), mass in kg. Each field
//! below names its unit; the model file keys carry the unit in their names.
//!
//! Loading walks the parsed TOML table key by key (instead of a bare
//! `toml::from_str`) so that every error names the full dotted key, e.g.
//! "models/x.toml: missing key `deformation.tau_s_s`" or
//! "models/x.toml: `insertion.sigma_n_per_mm` must be positive"; unknown keys
//! are rejected too (they are usually typos of a unit suffix). The types also
//! derive `Serialize`/`Deserialize` so that a model can be echoed as JSON.

use serde::{Deserialize, Serialize};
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
pub struct Deformation {
    /// Coefficients c_i of the static force f_s(x) = Σ c_i·x^i, x in mm,
    /// c_i in N/mm^i (c_0 in N).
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
pub struct EnergyCriterion {
    /// Which energy is compared.
    pub measure: EnergyMeasure,
    /// Critical energy, mJ.
    pub critical_energy_mj: f64,
}

/// Parameters of the `force` criterion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForceCriterion {
    /// Critical needle force, N.
    pub critical_force_n: f64,
}

/// Parameters of the `points` criterion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointsCriterion {
    /// Velocities of the measured rupture points, mm/s, strictly increasing.
    pub velocity_mm_s: Vec<f64>,
    /// Measured rupture depths below the surface at those velocities, mm.
    pub depth_mm: Vec<f64>,
}

/// The rupture section: the selected criterion and the parameter tables
/// (only the selected one is required).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
pub struct Output {
    /// Curve sample spacing in depth at the commanded velocity, mm (the
    /// sampling interval in time is `sample_dx_mm / v`).
    pub sample_dx_mm: f64,
}

// ---------------------------------------------------------------------------
// Loading.

struct Reader<'a> {
    source: &'a str,
}

impl Reader<'_> {
    fn missing(&self, key: &str) -> ModelError {
        ModelError::Missing {
            source_name: self.source.to_string(),
            key: key.to_string(),
        }
    }
    fn invalid(&self, key: &str, reason: impl Into<String>) -> ModelError {
        ModelError::Invalid {
            source_name: self.source.to_string(),
            key: key.to_string(),
            reason: reason.into(),
        }
    }

    fn join(prefix: &str, key: &str) -> String {
        if prefix.is_empty() {
            key.to_string()
        } else {
            format!("{prefix}.{key}")
        }
    }

    /// Reject keys of `table` (at `prefix`) not in `allowed`.
    fn only(&self, table: &Table, prefix: &str, allowed: &[&str]) -> Result<(), ModelError> {
        for k in table.keys() {
            if !allowed.contains(&k.as_str()) {
                return Err(ModelError::Unknown {
                    source_name: self.source.to_string(),
                    key: Self::join(prefix, k),
                });
            }
        }
        Ok(())
    }

    fn table<'t>(&self, t: &'t Table, prefix: &str, key: &str) -> Result<&'t Table, ModelError> {
        let full = Self::join(prefix, key);
        match t.get(key) {
            None => Err(self.missing(&full)),
            Some(Value::Table(tt)) => Ok(tt),
            Some(_) => Err(self.invalid(&full, "must be a table")),
        }
    }

    fn opt_table<'t>(
        &self,
        t: &'t Table,
        prefix: &str,
        key: &str,
    ) -> Result<Option<&'t Table>, ModelError> {
        match t.get(key) {
            None => Ok(None),
            Some(_) => self.table(t, prefix, key).map(Some),
        }
    }

    fn string(&self, t: &Table, prefix: &str, key: &str) -> Result<String, ModelError> {
        let full = Self::join(prefix, key);
        match t.get(key) {
            None => Err(self.missing(&full)),
            Some(Value::String(s)) => Ok(s.clone()),
            Some(_) => Err(self.invalid(&full, "must be a string")),
        }
    }

    fn num_value(&self, v: &Value, full: &str) -> Result<f64, ModelError> {
        let x = match v {
            Value::Float(f) => *f,
            Value::Integer(i) => *i as f64,
            _ => return Err(self.invalid(full, "must be a number")),
        };
        if !x.is_finite() {
            return Err(self.invalid(full, "must be finite"));
        }
        Ok(x)
    }

    fn num(&self, t: &Table, prefix: &str, key: &str) -> Result<f64, ModelError> {
        let full = Self::join(prefix, key);
        match t.get(key) {
            None => Err(self.missing(&full)),
            Some(v) => self.num_value(v, &full),
        }
    }

    fn positive(&self, t: &Table, prefix: &str, key: &str) -> Result<f64, ModelError> {
        let x = self.num(t, prefix, key)?;
        if x <= 0.0 {
            return Err(self.invalid(&Self::join(prefix, key), "must be positive"));
        }
        Ok(x)
    }

    fn non_negative(&self, t: &Table, prefix: &str, key: &str) -> Result<f64, ModelError> {
        let x = self.num(t, prefix, key)?;
        if x < 0.0 {
            return Err(self.invalid(&Self::join(prefix, key), "must not be negative"));
        }
        Ok(x)
    }

    fn nums(&self, t: &Table, prefix: &str, key: &str) -> Result<Vec<f64>, ModelError> {
        let full = Self::join(prefix, key);
        match t.get(key) {
            None => Err(self.missing(&full)),
            Some(Value::Array(a)) => a
                .iter()
                .enumerate()
                .map(|(i, v)| self.num_value(v, &format!("{full}[{i}]")))
                .collect(),
            Some(_) => Err(self.invalid(&full, "must be an array of numbers")),
        }
    }

    fn choice<T: Copy>(
        &self,
        t: &Table,
        prefix: &str,
        key: &str,
        options: &[(&str, T)],
    ) -> Result<T, ModelError> {
        let s = self.string(t, prefix, key)?;
        options
            .iter()
            .find(|(name, _)| *name == s)
            .map(|(_, v)| *v)
            .ok_or_else(|| {
                let names: Vec<String> = options.iter().map(|(n, _)| format!("\"{n}\"")).collect();
                self.invalid(
                    &Self::join(prefix, key),
                    format!("is \"{s}\"; expected one of {}", names.join(", ")),
                )
            })
    }
}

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
        let r = Reader {
            source: source_name,
        };
        r.only(
            &root,
            "",
            &[
                "name",
                "needle",
                "actuator",
                "deformation",
                "insertion",
                "rupture",
                "integration",
                "output",
            ],
        )?;
        let name = r.string(&root, "", "name")?;

        let t = r.table(&root, "", "needle")?;
        r.only(t, "needle", &["tip", "diameter_mm"])?;
        let needle = Needle {
            tip: r.string(t, "needle", "tip")?,
            diameter_mm: r.positive(t, "needle", "diameter_mm")?,
        };

        let t = r.table(&root, "", "actuator")?;
        r.only(
            t,
            "actuator",
            &[
                "moving_mass_kg",
                "time_constant_s",
                "standoff_mm",
                "feedforward",
            ],
        )?;
        let actuator = Actuator {
            moving_mass_kg: r.positive(t, "actuator", "moving_mass_kg")?,
            time_constant_s: r.positive(t, "actuator", "time_constant_s")?,
            standoff_mm: r.non_negative(t, "actuator", "standoff_mm")?,
            feedforward: r.choice(
                t,
                "actuator",
                "feedforward",
                &[
                    ("state", Feedforward::State),
                    ("paper", Feedforward::Paper),
                    ("none", Feedforward::None),
                ],
            )?,
        };

        let t = r.table(&root, "", "deformation")?;
        r.only(t, "deformation", &["fs_poly_n", "k_n_per_mm", "tau_s_s"])?;
        let fs_poly_n = r.nums(t, "deformation", "fs_poly_n")?;
        if fs_poly_n.is_empty() {
            return Err(r.invalid(
                "deformation.fs_poly_n",
                "must have at least one coefficient",
            ));
        }
        let deformation = Deformation {
            fs_poly_n,
            k_n_per_mm: r.non_negative(t, "deformation", "k_n_per_mm")?,
            tau_s_s: r.positive(t, "deformation", "tau_s_s")?,
        };
        // f_s must not push the needle out of the tissue on the range used, and must be a
        // number there: finite coefficients can still overflow (1e308·x at x > 1.8 mm).
        for i in 0..=1000 {
            let x = i as f64 * 0.1;
            if !deformation.fs(x).is_finite() {
                return Err(r.invalid(
                    "deformation.fs_poly_n",
                    format!("gives a static force f_s({x:.1} mm) too large for a number"),
                ));
            }
            if deformation.fs(x) < 0.0 {
                return Err(r.invalid(
                    "deformation.fs_poly_n",
                    format!(
                        "gives a negative static force f_s({x:.1} mm) = {:.4} N",
                        deformation.fs(x)
                    ),
                ));
            }
        }

        let t = r.table(&root, "", "insertion")?;
        r.only(
            t,
            "insertion",
            &["dp_n", "sigma_n_per_mm", "bs_n_s_per_m", "ck_n"],
        )?;
        let insertion = Insertion {
            dp_n: r.positive(t, "insertion", "dp_n")?,
            sigma_n_per_mm: r.positive(t, "insertion", "sigma_n_per_mm")?,
            bs_n_s_per_m: r.non_negative(t, "insertion", "bs_n_s_per_m")?,
            ck_n: r.non_negative(t, "insertion", "ck_n")?,
        };

        let t = r.table(&root, "", "rupture")?;
        r.only(t, "rupture", &["criterion", "energy", "force", "points"])?;
        let criterion = r.choice(
            t,
            "rupture",
            "criterion",
            &[
                ("energy", Criterion::Energy),
                ("force", Criterion::Force),
                ("points", Criterion::Points),
            ],
        )?;
        let energy = match r.opt_table(t, "rupture", "energy")? {
            None => None,
            Some(e) => {
                r.only(e, "rupture.energy", &["measure", "critical_energy_mj"])?;
                Some(EnergyCriterion {
                    measure: r.choice(
                        e,
                        "rupture.energy",
                        "measure",
                        &[
                            ("stored", EnergyMeasure::Stored),
                            ("work", EnergyMeasure::Work),
                        ],
                    )?,
                    critical_energy_mj: r.positive(e, "rupture.energy", "critical_energy_mj")?,
                })
            }
        };
        let force = match r.opt_table(t, "rupture", "force")? {
            None => None,
            Some(f) => {
                r.only(f, "rupture.force", &["critical_force_n"])?;
                Some(ForceCriterion {
                    critical_force_n: r.positive(f, "rupture.force", "critical_force_n")?,
                })
            }
        };
        let points = match r.opt_table(t, "rupture", "points")? {
            None => None,
            Some(p) => {
                r.only(p, "rupture.points", &["velocity_mm_s", "depth_mm"])?;
                let velocity_mm_s = r.nums(p, "rupture.points", "velocity_mm_s")?;
                let depth_mm = r.nums(p, "rupture.points", "depth_mm")?;
                if velocity_mm_s.is_empty() {
                    return Err(r.invalid("rupture.points.velocity_mm_s", "must not be empty"));
                }
                if velocity_mm_s.len() != depth_mm.len() {
                    return Err(r.invalid(
                        "rupture.points.depth_mm",
                        format!(
                            "has {} entries but `rupture.points.velocity_mm_s` has {}",
                            depth_mm.len(),
                            velocity_mm_s.len()
                        ),
                    ));
                }
                if velocity_mm_s.iter().any(|v| *v <= 0.0) {
                    return Err(r.invalid("rupture.points.velocity_mm_s", "must be positive"));
                }
                if velocity_mm_s.windows(2).any(|w| w[1] <= w[0]) {
                    return Err(r.invalid(
                        "rupture.points.velocity_mm_s",
                        "must be strictly increasing",
                    ));
                }
                if depth_mm.iter().any(|d| *d <= 0.0) {
                    return Err(r.invalid("rupture.points.depth_mm", "must be positive"));
                }
                Some(PointsCriterion {
                    velocity_mm_s,
                    depth_mm,
                })
            }
        };
        let selected_missing = match criterion {
            Criterion::Energy => energy.is_none().then_some("rupture.energy"),
            Criterion::Force => force.is_none().then_some("rupture.force"),
            Criterion::Points => points.is_none().then_some("rupture.points"),
        };
        if let Some(key) = selected_missing {
            return Err(r.missing(key));
        }
        let rupture = Rupture {
            criterion,
            energy,
            force,
            points,
        };

        let t = r.table(&root, "", "integration")?;
        r.only(
            t,
            "integration",
            &["rtol", "atol", "max_step_s", "event_tol_s"],
        )?;
        let integration = Integration {
            rtol: r.positive(t, "integration", "rtol")?,
            atol: r.positive(t, "integration", "atol")?,
            max_step_s: r.positive(t, "integration", "max_step_s")?,
            event_tol_s: r.positive(t, "integration", "event_tol_s")?,
        };
        if integration.rtol < 1e-14 {
            return Err(r.invalid(
                "integration.rtol",
                "must be at least 1e-14 (round-off limit)",
            ));
        }

        let t = r.table(&root, "", "output")?;
        r.only(t, "output", &["sample_dx_mm"])?;
        let output = Output {
            sample_dx_mm: r.positive(t, "output", "sample_dx_mm")?,
        };

        Ok(Model {
            name,
            needle,
            actuator,
            deformation,
            insertion,
            rupture,
            integration,
            output,
        })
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
