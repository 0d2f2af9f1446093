// orifice report: filters, keyboard navigation, plot links and the review loop.
// Plain JS, no network; decisions are kept in localStorage under the run's id.
(function () {
  "use strict";
  var runEl = document.getElementById("run");
  var runId = runEl ? runEl.getAttribute("data-run-id") : "unknown";
  var storeKey = "orifice-decisions:" + runId;
  var cards = Array.prototype.slice.call(document.querySelectorAll("#cards .card"));
  var byFile = {};
  var decisions = {};
  var current = -1;

  try {
    decisions = JSON.parse(window.localStorage.getItem(storeKey) || "{}") || {};
  } catch (e) {
    decisions = {};
  }
  function save() {
    try {
      window.localStorage.setItem(storeKey, JSON.stringify(decisions));
    } catch (e) {
      /* storage may be disabled; decisions still work until the page is closed */
    }
  }

  cards.forEach(function (c) { byFile[c.getAttribute("data-file")] = c; });

  function decisionOf(c) {
    var d = decisions[c.getAttribute("data-file")];
    return d && d.decision ? d.decision : "";
  }

  function show(c) {
    var d = decisions[c.getAttribute("data-file")] || {};
    var verdict = d.decision || "";
    if (verdict) { c.setAttribute("data-decision", verdict); } else { c.removeAttribute("data-decision"); }
    c.querySelector(".accept").setAttribute("aria-pressed", verdict === "accept" ? "true" : "false");
    c.querySelector(".reject").setAttribute("aria-pressed", verdict === "reject" ? "true" : "false");
    var note = c.querySelector(".note");
    if (document.activeElement !== note) { note.value = d.note || ""; }
    c.querySelector(".decision").textContent = verdict === "accept" ? "accepted" : verdict === "reject" ? "rejected" : "";
  }

  function counts() {
    var undecided = 0;
    var shown = 0;
    cards.forEach(function (c) {
      if (!decisionOf(c)) { undecided++; }
      if (!c.hidden) { shown++; }
    });
    var u = document.getElementById("undecided");
    if (u) { u.textContent = undecided + " of " + cards.length + " undecided"; }
    var s = document.getElementById("shown");
    if (s) { s.textContent = "showing " + shown + " of " + cards.length; }
  }

  function decide(c, verdict) {
    var file = c.getAttribute("data-file");
    var d = decisions[file] || {};
    if (verdict === "accept" && c.querySelector(".accept").disabled) { return; }
    d.decision = d.decision === verdict ? "" : verdict;
    if (!d.decision && !d.note) { delete decisions[file]; } else { decisions[file] = d; }
    save();
    show(c);
    counts();
  }

  function value(id) {
    var el = document.getElementById(id);
    return el ? el.value : "";
  }

  function filter() {
    var status = value("f-status");
    var flag = value("f-flag");
    var v = value("f-velocity");
    var dec = value("f-decision");
    cards.forEach(function (c) {
      var group = c.getAttribute("data-group");
      var ok = true;
      if (status === "look") {
        ok = group === "error" || group === "no_hole" || group === "review" || group === "flagged";
      } else if (status) {
        ok = group === status;
      }
      if (ok && flag) { ok = (";" + c.getAttribute("data-flags") + ";").indexOf(";" + flag + ";") >= 0; }
      if (ok && v) { ok = c.getAttribute("data-v") === v; }
      if (ok && dec) {
        var d = decisionOf(c);
        ok = dec === "undecided" ? !d : d === dec;
      }
      c.hidden = !ok;
    });
    counts();
  }

  function csvCell(s) {
    s = String(s);
    return /[",\r\n]|^\s|\s$/.test(s) ? '"' + s.replace(/"/g, '""') + '"' : s;
  }

  // The decisions as `--decisions` reads them, in the order of measurements.csv.
  function decisionsCsv() {
    var lines = ["file,decision,note"];
    cards.slice().sort(function (a, b) {
      return a.getAttribute("data-i") - b.getAttribute("data-i");
    }).forEach(function (c) {
      var d = decisions[c.getAttribute("data-file")];
      if (d && d.decision) {
        lines.push([c.getAttribute("data-file"), d.decision, d.note || ""].map(csvCell).join(","));
      }
    });
    return lines.join("\n") + "\n";
  }
  window.orificeDecisionsCsv = decisionsCsv;

  function download() {
    var blob = new Blob([decisionsCsv()], { type: "text/csv" });
    var a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = "decisions.csv";
    document.body.appendChild(a);
    a.click();
    a.remove();
  }

  function visible() { return cards.filter(function (c) { return !c.hidden; }); }

  function go(c) {
    if (!c) { return; }
    cards.forEach(function (o) { o.classList.remove("current"); });
    c.classList.add("current");
    current = cards.indexOf(c);
    c.scrollIntoView({ block: "start" });
    c.focus({ preventScroll: true });
  }

  function step(delta) {
    var vis = visible();
    if (!vis.length) { return; }
    var at = vis.indexOf(cards[current]);
    var next = at < 0 ? (delta > 0 ? 0 : vis.length - 1) : Math.min(vis.length - 1, Math.max(0, at + delta));
    go(vis[next]);
  }

  document.addEventListener("click", function (ev) {
    var t = ev.target;
    var pt = t.closest ? t.closest("[data-card]") : null;
    if (pt) {
      var c = document.getElementById(pt.getAttribute("data-card"));
      if (c && c.hidden) {
        ["f-status", "f-flag", "f-velocity", "f-decision"].forEach(function (id) {
          var el = document.getElementById(id);
          if (el) { el.value = ""; }
        });
        filter();
      }
      go(c);
      return;
    }
    var card = t.closest ? t.closest(".card") : null;
    if (card && t.classList.contains("accept")) { decide(card, "accept"); }
    if (card && t.classList.contains("reject")) { decide(card, "reject"); }
    if (card && t.tagName !== "INPUT" && t.tagName !== "A" && t.tagName !== "BUTTON") { current = cards.indexOf(card); }
  });

  document.addEventListener("input", function (ev) {
    var t = ev.target;
    if (!t.classList || !t.classList.contains("note")) { return; }
    var c = t.closest(".card");
    var file = c.getAttribute("data-file");
    var d = decisions[file] || {};
    d.note = t.value;
    if (!d.decision && !d.note) { delete decisions[file]; } else { decisions[file] = d; }
    save();
  });

  document.addEventListener("change", function (ev) {
    if (ev.target.id && ev.target.id.indexOf("f-") === 0) { filter(); }
  });

  document.addEventListener("mouseover", function (ev) {
    var pt = ev.target.closest ? ev.target.closest("[data-card]") : null;
    var out = document.getElementById("plot-hover");
    if (pt && out) {
      var title = pt.querySelector("title");
      out.textContent = title ? title.textContent : "";
    }
  });

  document.addEventListener("keydown", function (ev) {
    var t = ev.target;
    if (ev.ctrlKey || ev.metaKey || ev.altKey) { return; }
    if (t.tagName === "INPUT" || t.tagName === "SELECT" || t.tagName === "TEXTAREA") {
      if (ev.key === "Escape") { t.blur(); }
      return;
    }
    var k = ev.key;
    if (k === "j" || k === "ArrowDown" || k === "ArrowRight") { step(1); ev.preventDefault(); }
    else if (k === "k" || k === "ArrowUp" || k === "ArrowLeft") { step(-1); ev.preventDefault(); }
    else if ((k === "a" || k === "r") && cards[current]) { decide(cards[current], k === "a" ? "accept" : "reject"); }
    else if (k === "n" && cards[current]) { cards[current].querySelector(".note").focus(); ev.preventDefault(); }
    else if (k === "Enter" && ev.target.closest && ev.target.closest("[data-card]")) { ev.target.closest("[data-card]").dispatchEvent(new MouseEvent("click", { bubbles: true })); }
  });

  var dl = document.getElementById("download");
  if (dl) { dl.addEventListener("click", download); }
  var clear = document.getElementById("clear");
  if (clear) {
    clear.addEventListener("click", function () {
      if (window.confirm("Forget every decision and note made on this page?")) {
        decisions = {};
        save();
        cards.forEach(show);
        filter();
      }
    });
  }

  cards.forEach(show);
  filter();
  document.documentElement.setAttribute("data-ready", "1");
  if (window.performance && performance.mark) { performance.mark("orifice-ready"); }
})();
