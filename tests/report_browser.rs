//! report.html in real browsers: headless Chromium driven through the DevTools protocol
//! (tests/common/cdp.rs) and headless Firefox through WebDriver BiDi (tests/common/bidi.rs),
//! with the same checks. On a small `orifice synth` batch they check that the page loads
//! without console errors, has a card per row, that every thumbnail decodes, that the filters
//! hide and show the right cards, that j/k move between cards, that clicking a plot point
//! scrolls to its card (clearing a filter that hides it), and that Accept/Reject with notes
//! and "Download decisions" give the decisions.csv that `--decisions` reads, kept across a
//! reload.
//!
//! Each skips, saying so, only when its browser is not found (`$ORIFICE_BROWSER`, or chromium,
//! chromium-browser, google-chrome on PATH; `$ORIFICE_FIREFOX`, or firefox-esr, firefox); with
//! `ORIFICE_REQUIRE_BROWSER` and `ORIFICE_REQUIRE_FIREFOX` set (as `.ci/run` sets them) a
//! missing browser fails the test instead.
#![cfg(unix)]

#[path = "common/bidi.rs"]
mod bidi;
#[path = "common/cdp.rs"]
mod cdp;

use crate::common;

use common::{measurements, orifice, s, synth_set};
use orifice::{Measurement, Status};
use serde_json::Value;
use std::path::Path;

/// A batch of eight synthetic frames (two per velocity) and one file that is not an image.
fn batch(dir: &Path) -> std::path::PathBuf {
    let set = synth_set(&dir.join("frames"), 8, 3, "640x480");
    std::fs::write(set.join("v040").join("zz_broken.jpg"), b"not an image").unwrap();
    let out = dir.join("out");
    let o = orifice()
        .arg("measure")
        .arg(&set)
        .args(["--scale", "200", "--overlays", "--out", s(&out)])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

fn strings(v: Value) -> Vec<String> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_str().unwrap().to_string())
        .collect()
}

const VISIBLE: &str =
    "[...document.querySelectorAll('#cards .card')].filter(c => !c.hidden).map(c => c.dataset.file)";

/// What the checks need of a browser page, from Chromium (DevTools protocol) or Firefox
/// (WebDriver BiDi).
trait Page {
    fn navigate(&mut self, url: &str) -> Result<(), String>;
    fn reload(&mut self) -> Result<(), String>;
    fn eval(&mut self, expression: &str) -> Result<Value, String>;
    fn click(&mut self, x: f64, y: f64) -> Result<(), String>;
    fn key(&mut self, key: &str) -> Result<(), String>;
    fn errors(&mut self) -> Vec<String>;
}

macro_rules! page_for {
    ($t:ty) => {
        impl Page for $t {
            fn navigate(&mut self, url: &str) -> Result<(), String> {
                <$t>::navigate(self, url)
            }
            fn reload(&mut self) -> Result<(), String> {
                <$t>::reload(self)
            }
            fn eval(&mut self, expression: &str) -> Result<Value, String> {
                <$t>::eval(self, expression)
            }
            fn click(&mut self, x: f64, y: f64) -> Result<(), String> {
                <$t>::click(self, x, y)
            }
            fn key(&mut self, key: &str) -> Result<(), String> {
                <$t>::key(self, key)
            }
            fn errors(&mut self) -> Vec<String> {
                <$t>::errors(self)
            }
        }
    };
}
page_for!(cdp::Browser);
page_for!(bidi::Firefox);

fn set_filter(b: &mut dyn Page, id: &str, value: &str) {
    b.eval(&format!(
        "(() => {{ const s = document.getElementById('{id}'); s.value = '{value}'; \
         s.dispatchEvent(new Event('change', {{bubbles: true}})); }})()"
    ))
    .unwrap();
}

fn sorted(mut v: Vec<String>) -> Vec<String> {
    v.sort();
    v
}

fn files<'a>(rows: impl Iterator<Item = &'a Measurement>) -> Vec<String> {
    sorted(rows.map(|r| r.file.clone()).collect())
}

fn wait_ready(b: &mut dyn Page) {
    for _ in 0..200 {
        if b.eval("document.documentElement.dataset.ready").unwrap() == "1" {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(25));
    }
    panic!("the page's script never finished");
}

#[test]
fn the_report_works_in_headless_chromium() {
    let Some(binary) = cdp::find_browser() else {
        assert!(
            std::env::var_os("ORIFICE_REQUIRE_BROWSER").is_none(),
            "ORIFICE_REQUIRE_BROWSER is set, but no browser was found (install chromium or set \
             ORIFICE_BROWSER)"
        );
        eprintln!(
            "report_browser: skipped: no Chromium or Chrome found (install Debian's chromium \
             package, or set ORIFICE_BROWSER to a browser binary)"
        );
        return;
    };
    let mut b = cdp::Browser::launch(&binary).unwrap();
    check_the_page(&mut b);
}

/// The same checks in Firefox (ESR), through WebDriver BiDi. It skips when no Firefox is found
/// (`$ORIFICE_FIREFOX`, or firefox-esr, firefox on PATH), unless `ORIFICE_REQUIRE_FIREFOX` is
/// set (as `.ci/run` sets it after installing Debian's firefox-esr).
#[test]
fn the_report_works_in_headless_firefox() {
    let Some(binary) = bidi::find_firefox() else {
        assert!(
            std::env::var_os("ORIFICE_REQUIRE_FIREFOX").is_none(),
            "ORIFICE_REQUIRE_FIREFOX is set, but no Firefox was found (install firefox-esr or \
             set ORIFICE_FIREFOX)"
        );
        eprintln!("report_browser: skipped: no Firefox found (install Debian's firefox-esr)");
        return;
    };
    let mut b = bidi::Firefox::launch(&binary).unwrap();
    check_the_page(&mut b);
}

/// Load the review page of a small batch and use it as a person would.
fn check_the_page(b: &mut dyn Page) {
    let tmp = tempfile::tempdir().unwrap();
    let out = batch(tmp.path());
    let rows = measurements(&out);
    assert_eq!(rows.len(), 9);
    b.navigate(&cdp::file_url(&out.join("report.html")))
        .unwrap();
    wait_ready(b);

    // One card per row, every thumbnail decodes, in card order: the error row first.
    let cards = strings(
        b.eval("[...document.querySelectorAll('#cards .card')].map(c => c.dataset.file)")
            .unwrap(),
    );
    assert_eq!(sorted(cards.clone()), files(rows.iter()));
    let error_file = rows
        .iter()
        .find(|r| r.status == Status::Error)
        .unwrap()
        .file
        .clone();
    assert_eq!(cards[0], error_file);
    let widths = b
        .eval(
            "Promise.all([...document.querySelectorAll('.thumb img')].map(i => { \
             i.loading = 'eager'; return i.decode().then(() => i.naturalWidth, () => 0); }))",
        )
        .unwrap();
    let widths: Vec<u64> = widths
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_u64().unwrap())
        .collect();
    assert_eq!(
        widths.len(),
        rows.len() - 1,
        "every row but the error row has a thumbnail"
    );
    assert!(widths.iter().all(|&w| w == 320), "{widths:?}");

    // The filters hide and show the right cards.
    set_filter(b, "f-status", "error");
    assert_eq!(strings(b.eval(VISIBLE).unwrap()), [error_file.as_str()]);
    set_filter(b, "f-status", "");
    set_filter(b, "f-velocity", "40");
    let at_40 = files(rows.iter().filter(|r| r.velocity_mm_s == Some(40.0)));
    assert!(at_40.len() >= 2, "{at_40:?}");
    assert_eq!(sorted(strings(b.eval(VISIBLE).unwrap())), at_40);
    set_filter(b, "f-status", "look");
    let look = files(rows.iter().filter(|r| {
        r.velocity_mm_s == Some(40.0) && (r.status != Status::Ok || !r.flags.is_empty())
    }));
    assert_eq!(sorted(strings(b.eval(VISIBLE).unwrap())), look);
    set_filter(b, "f-status", "");
    set_filter(b, "f-velocity", "");
    assert_eq!(strings(b.eval(VISIBLE).unwrap()).len(), rows.len());
    assert_eq!(
        b.eval("document.getElementById('shown').textContent")
            .unwrap(),
        format!("showing {0} of {0}", rows.len())
    );

    // j and k move between the cards.
    b.key("j").unwrap();
    b.key("j").unwrap();
    let focused = "document.activeElement.dataset.file";
    assert_eq!(b.eval(focused).unwrap(), cards[1].as_str());
    b.key("k").unwrap();
    assert_eq!(b.eval(focused).unwrap(), cards[0].as_str());
    b.key("ArrowDown").unwrap();
    assert_eq!(b.eval(focused).unwrap(), cards[1].as_str());

    // Clicking a plot point scrolls to its card, clearing a filter that hides it; pointing at
    // it names the file.
    let last = cards.last().unwrap().clone();
    let last_i = rows.iter().position(|r| r.file == last).unwrap();
    set_filter(b, "f-status", "error");
    b.eval("document.getElementById('plot-svg').scrollIntoView({block: 'center'})")
        .unwrap();
    let at = b
        .eval(&format!(
            "(() => {{ const r = document.querySelector('[data-card=\"c{last_i}\"] circle')\
             .getBoundingClientRect(); return [r.x + r.width / 2, r.y + r.height / 2]; }})()"
        ))
        .unwrap();
    b.click(at[0].as_f64().unwrap(), at[1].as_f64().unwrap())
        .unwrap();
    let seen = b
        .eval(&format!(
            "(() => {{ const c = document.getElementById('c{last_i}'); \
             return [c.hidden, Math.round(c.getBoundingClientRect().top), \
             c.classList.contains('current'), document.getElementById('f-status').value, \
             document.getElementById('plot-hover').textContent]; }})()"
        ))
        .unwrap();
    assert_eq!(seen[0], false, "the card is shown again: {seen}");
    let height = b.eval("window.innerHeight").unwrap().as_i64().unwrap();
    let top = seen[1].as_i64().unwrap();
    assert!(
        (0..height / 2).contains(&top),
        "scrolled to the card: {seen}"
    );
    assert_eq!(seen[2], true, "{seen}");
    assert_eq!(seen[3], "", "{seen}");
    assert!(seen[4].as_str().unwrap().starts_with(&last), "{seen}");

    // Accept, reject and notes; the page counts what is left, and the download is the
    // decisions file --decisions reads, in the order of measurements.csv.
    let measured: Vec<&Measurement> = rows
        .iter()
        .filter(|r| matches!(r.status, Status::Ok | Status::Review))
        .collect();
    let (accepted, rejected) = (measured[0].file.clone(), measured[1].file.clone());
    let click = |b: &mut dyn Page, file: &str, what: &str| {
        b.eval(&format!(
            "document.querySelector('.card[data-file=\"{file}\"] .{what}').click()"
        ))
        .unwrap();
    };
    let note = |b: &mut dyn Page, file: &str, text: &str| {
        b.eval(&format!(
            "(() => {{ const n = document.querySelector('.card[data-file=\"{file}\"] .note'); \
             n.value = {}; n.dispatchEvent(new Event('input', {{bubbles: true}})); }})()",
            serde_json::to_string(text).unwrap()
        ))
        .unwrap();
    };
    click(b, &error_file, "accept"); // disabled: no measurement to accept
    click(b, &error_file, "reject");
    click(b, &accepted, "accept");
    note(b, &accepted, "rim checked");
    click(b, &rejected, "reject");
    click(b, &rejected, "accept");
    click(b, &rejected, "reject");
    note(b, &rejected, "hair, \"thick\"");
    let undecided = format!("{} of {} undecided", rows.len() - 3, rows.len());
    assert_eq!(
        b.eval("document.getElementById('undecided').textContent")
            .unwrap(),
        undecided.as_str()
    );
    let csv = b
        .eval(
            "(async () => { const blobs = []; const make = URL.createObjectURL; \
             URL.createObjectURL = blob => { blobs.push(blob); return make(blob); }; \
             document.getElementById('download').click(); URL.createObjectURL = make; \
             return blobs.length === 1 ? await blobs[0].text() : 'blobs: ' + blobs.length; })()",
        )
        .unwrap();
    let mut want = String::from("file,decision,note\n");
    for r in &rows {
        if r.file == accepted {
            want.push_str(&format!("{},accept,rim checked\n", r.file));
        } else if r.file == rejected {
            want.push_str(&format!("{},reject,\"hair, \"\"thick\"\"\"\n", r.file));
        } else if r.file == error_file {
            want.push_str(&format!("{},reject,\n", r.file));
        }
    }
    assert_eq!(csv, want.as_str());
    let decisions = tmp.path().join("decisions.csv");
    std::fs::write(&decisions, csv.as_str().unwrap()).unwrap();
    let o = orifice()
        .arg("table")
        .arg(out.join("measurements.csv"))
        .arg("--decisions")
        .arg(&decisions)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let parsed = orifice::decisions::Decisions::read(&decisions).unwrap();
    let notes: Vec<&str> = parsed.decisions.iter().map(|d| d.note.as_str()).collect();
    assert!(notes.contains(&"hair, \"thick\""), "{notes:?}");

    // The decisions survive a reload (localStorage, keyed by the run).
    b.reload().unwrap();
    wait_ready(b);
    assert_eq!(
        b.eval("window.orificeDecisionsCsv()").unwrap(),
        want.as_str()
    );
    assert_eq!(
        b.eval("document.getElementById('undecided').textContent")
            .unwrap(),
        undecided.as_str()
    );
    assert_eq!(
        b.eval(&format!(
            "document.querySelector('.card[data-file=\"{rejected}\"] .note').value"
        ))
        .unwrap(),
        "hair, \"thick\""
    );

    let errors = b.errors();
    assert!(errors.is_empty(), "console errors: {errors:#?}");
}

/// The median of a few timings (ms).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The report's size and load time, and what it adds to `measure`'s wall time, for batches of
/// synthetic 640×480 frames: a benchmark, run only when asked for, e.g.
///
/// ```text
/// ORIFICE_REPORT_BENCH=40,2000 cargo test --test integration -- --nocapture report_size
/// ```
///
/// For each size it prints the page size, `measure` with and without the report (best of two),
/// `orifice report` (which decodes every photo again), and in headless Chromium the median of
/// three loads: DOMContentLoaded, the page's script ready, the load event and first
/// contentful paint, from navigation start.
#[test]
fn report_size_and_load_time() {
    let Ok(sizes) = std::env::var("ORIFICE_REPORT_BENCH") else {
        return;
    };
    let binary = cdp::find_browser().expect("the benchmark needs a browser");
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "| frames | report.html | per card | measure --no-report | measure | added | orifice report | DOMContentLoaded | script ready | load | first paint |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for n in sizes.split(',').map(|s| s.trim().parse::<usize>().unwrap()) {
        let tmp = tempfile::tempdir().unwrap();
        let set = synth_set(&tmp.path().join("frames"), n, 7, "640x480");
        let out = tmp.path().join("out");
        let time = |extra: &[&str]| {
            let t = std::time::Instant::now();
            let o = orifice()
                .arg("measure")
                .arg(&set)
                .args([
                    "--scale",
                    "200",
                    "--jobs",
                    &jobs.to_string(),
                    "--out",
                    s(&out),
                ])
                .arg("--overwrite")
                .args(extra)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            t.elapsed().as_secs_f64()
        };
        let without = time(&["--no-report"]).min(time(&["--no-report"]));
        let with = time(&[]).min(time(&[]));
        let t = std::time::Instant::now();
        let o = orifice().args(["report", s(&out)]).output().unwrap();
        assert!(o.status.success());
        let rebuild = t.elapsed().as_secs_f64();
        let page = out.join("report.html");
        let bytes = std::fs::metadata(&page).unwrap().len() as f64;
        let mut b = cdp::Browser::launch(&binary).unwrap();
        let url = cdp::file_url(&page);
        let (mut dcl, mut ready, mut load, mut paint) = (vec![], vec![], vec![], vec![]);
        for _ in 0..3 {
            b.navigate("about:blank").unwrap();
            b.navigate(&url).unwrap();
            wait_ready(&mut b);
            let t = b
                .eval(
                    "(() => { const nav = performance.getEntriesByType('navigation')[0]; \
                     const r = performance.getEntriesByName('orifice-ready')[0]; \
                     const p = performance.getEntriesByName('first-contentful-paint')[0]; \
                     return [nav.domContentLoadedEventEnd, r ? r.startTime : -1, nav.loadEventEnd, \
                     p ? p.startTime : -1]; })()",
                )
                .unwrap();
            let f = |i: usize| t[i].as_f64().unwrap();
            dcl.push(f(0));
            ready.push(f(1));
            load.push(f(2));
            paint.push(f(3));
        }
        assert!(b.errors().is_empty(), "{:#?}", b.errors());
        println!(
            "| {n} | {:.1} MB | {:.1} kB | {without:.2} s | {with:.2} s | {:+.1} % | {rebuild:.2} s | {:.0} ms | {:.0} ms | {:.0} ms | {} |",
            bytes / 1e6,
            bytes / n as f64 / 1e3,
            100.0 * (with / without - 1.0),
            median(dcl),
            median(ready),
            median(load),
            // Chromium records no paint entry for a page drawn before the entry is read.
            match median(paint) {
                p if p < 0.0 => "n/a".to_string(),
                p => format!("{p:.0} ms"),
            }
        );
    }
}
