//! CLI tests of `orifice simulate` with the bundled model.

use crate::common;

use common::{model, orifice, run_args, Out};

#[test]
fn predictions_at_the_papers_velocities() {
    let dir = tempfile::tempdir().unwrap();
    let curves = dir.path().join("curves");
    let o = orifice()
        .args(["simulate", "--velocity", "4,40,80,100", "--json", "--model"])
        .arg(model())
        .arg("--curves")
        .arg(&curves)
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let results = doc["results"].as_array().unwrap();
    assert_eq!(results.len(), 4);
    let keys = [
        "velocity_mm_s",
        "rupture_depth_mm",
        "rupture_force_n",
        "rupture_time_s",
        "work_to_rupture_mj",
        "saturation_velocity_mm_s",
        "final_force_n",
    ];
    for r in results {
        for k in keys {
            assert!(r[k].is_number(), "{k} in {r}");
        }
    }
    // The model's qualitative result: faster insertions rupture the tissue sooner.
    let depths: Vec<f64> = results
        .iter()
        .map(|r| r["rupture_depth_mm"].as_f64().unwrap())
        .collect();
    assert!(depths.windows(2).all(|w| w[1] < w[0]), "{depths:?}");
    assert!(doc["model"].is_object());
    for v in ["4", "40", "80", "100"] {
        let text = std::fs::read_to_string(curves.join(format!("v{v}.csv"))).unwrap();
        assert_eq!(
            text.lines().next().unwrap(),
            "t_s,x_mm,v_mm_s,force_n,friction_n,control_n,phase"
        );
        assert!(text.lines().count() > 50);
        assert!(text.contains(",insertion"));
    }
}

#[test]
fn a_broken_model_file_names_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(model()).unwrap();
    let broken = text.replacen("tau_s_s", "tau_typo_s", 1);
    assert_ne!(broken, text, "the model has a tau_s_s key");
    let p = dir.path().join("broken.toml");
    std::fs::write(&p, broken).unwrap();
    let o = orifice()
        .args(["simulate", "--velocity", "10", "--model"])
        .arg(&p)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("broken.toml") && err.contains("tau"), "{err}");
    let o = orifice()
        .args(["simulate", "--velocity", "0", "--model"])
        .arg(model())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

fn measurements(dir: &std::path::Path, areas: &[(f64, [f64; 3])]) -> String {
    let mut s = String::from("file,velocity_mm_s,status,r1_mm,r2_mm,area_mm2\n");
    for (v, a) in areas {
        for (i, x) in a.iter().enumerate() {
            let r1 = (x / std::f64::consts::PI / 0.8).sqrt();
            s.push_str(&format!("v{v}/{i}.jpg,{v},ok,{r1},{},{x}\n", 0.8 * r1));
        }
    }
    let p = dir.join(format!("m{}.csv", areas[0].1[0]));
    std::fs::write(&p, s).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn crosscheck_gives_a_verdict_with_reasons() {
    let dir = tempfile::tempdir().unwrap();
    let m = model();
    let model = m.to_str().unwrap();
    let falling = measurements(
        dir.path(),
        &[
            (4.0, [2.8, 2.9, 3.0]),
            (40.0, [2.6, 2.7, 2.8]),
            (100.0, [1.6, 1.7, 1.8]),
        ],
    );
    let Out {
        code,
        stdout: out,
        stderr: err,
    } = run_args(&["crosscheck", &falling, "--model", model, "--json"]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["verdict"], "consistent");
    assert_eq!(j["groups"].as_array().unwrap().len(), 3);
    assert!(j["agreement"]
        .as_array()
        .unwrap()
        .iter()
        .any(|a| a["prediction"] == "rupture_depth_mm" && a["kendall_tau"] == 1.0));
    assert!(j["kappa_mm2_per_mj"].as_f64().unwrap() > 0.0);
    let rising = measurements(
        dir.path(),
        &[
            (4.0, [1.6, 1.7, 1.8]),
            (40.0, [2.6, 2.7, 2.8]),
            (100.0, [2.8, 2.9, 3.0]),
        ],
    );
    let Out {
        code, stdout: out, ..
    } = run_args(&["crosscheck", &rising, "--model", model]);
    assert_eq!(code, 0);
    assert!(out.contains("verdict: inconsistent"), "{out}");
    assert!(out.contains("does not fall"), "{out}");
    let one = measurements(dir.path(), &[(4.0, [2.0, 2.1, 2.2])]);
    let Out {
        code, stderr: err, ..
    } = run_args(&["crosscheck", &one, "--model", model]);
    assert_eq!(code, 2);
    assert!(err.contains("two velocities"), "{err}");
}

#[test]
fn fracture_work_integrates_the_difference() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, f: &dyn Fn(f64) -> f64, n: usize, to: f64| {
        let mut s = String::from("depth_mm,force_n,extra\n");
        for i in 0..n {
            let d = to * i as f64 / (n - 1) as f64;
            s.push_str(&format!("{d},{},x\n", f(d)));
        }
        let p = dir.path().join(name);
        std::fs::write(&p, s).unwrap();
        p.to_str().unwrap().to_string()
    };
    let p = write("p.csv", &|x| 0.1 * x + 1.0, 81, 20.0);
    let q = write("q.csv", &|x| 0.05 * x, 41, 30.0);
    let Out {
        code,
        stdout: out,
        stderr: err,
    } = run_args(&["fracture-work", "--first", &p, "--second", &q, "--json"]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    // ∫₀²⁰ (0.05·x + 1) dx = 30 mJ.
    assert!(
        (j["fracture_work_mj"].as_f64().unwrap() - 30.0).abs() < 1e-9,
        "{j}"
    );
    assert!(!err.contains("warning"), "{err}");
    // The curves the wrong way round: the number is printed, and a warning says why it is odd.
    let Out {
        code,
        stdout: out,
        stderr: err,
    } = run_args(&["fracture-work", "--first", &q, "--second", &p]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("fracture_work_mj -30.0"), "{out}");
    assert!(err.contains("negative") && err.contains("swapped"), "{err}");
    let svg = dir.path().join("fw.svg");
    let Out {
        code, stderr: err, ..
    } = run_args(&[
        "fracture-work",
        "--first",
        &p,
        "--second",
        &q,
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        text.contains("P − P′") && text.contains("depth (mm)") && text.contains("30.000 mJ"),
        "labels"
    );
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "depth,force\n1,2\n").unwrap();
    let Out {
        code, stderr: err, ..
    } = run_args(&[
        "fracture-work",
        "--first",
        bad.to_str().unwrap(),
        "--second",
        &q,
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("bad.csv") && err.contains("depth_mm"), "{err}");
}

#[test]
fn the_papers_figures_are_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let m = model();
    for name in ["figs.svg", "figs.png"] {
        let p = dir.path().join(name);
        let Out {
            code, stderr: err, ..
        } = run_args(&[
            "simulate",
            "--velocity",
            "10",
            "--model",
            m.to_str().unwrap(),
            "--plot",
            p.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        if name.ends_with(".svg") {
            let svg = std::fs::read_to_string(&p).unwrap();
            for label in [
                "Fig. 7",
                "Fig. 8",
                "needle displacement (mm)",
                "force (N)",
                "100 mm/s",
            ] {
                assert!(svg.contains(label), "{label}");
            }
        } else {
            let img = image::open(&p).unwrap();
            assert_eq!((img.width(), img.height()), (1400, 560));
        }
    }
    let Out {
        code, stderr: err, ..
    } = run_args(&[
        "simulate",
        "--velocity",
        "10",
        "--model",
        m.to_str().unwrap(),
        "--plot",
        "x.gif",
    ]);
    assert_eq!(code, 1);
    assert!(err.contains(".svg or .png"), "{err}");
}
