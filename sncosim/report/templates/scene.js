// Scene viewer: bird's-eye view with a step scrubber and a timeline (data in SCENE; y already negated).
(function () {
  "use strict";
  var NS = "http://www.w3.org/2000/svg";
  var S = SCENE, n = S.times.length;
  var bev = document.getElementById("bev"), tl = document.getElementById("timeline");
  var scrub = document.getElementById("scrub"), clock = document.getElementById("clock");
  var status = document.getElementById("status"), play = document.getElementById("play");
  var VIEW_W = 120, VIEW_H = VIEW_W * 560 / 760;  // m shown around the ego
  var KIND_COLORS = ["#8d8d8d", "#6d6d6d", "#5d7d8d", "#ef8a17", "#ef8a17"];
  function el(tag, attrs, parent) {
    var e = document.createElementNS(NS, tag);
    for (var k in attrs) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  }
  function pts(a) { return a.map(function (p) { return p[0].toFixed(2) + "," + p[1].toFixed(2); }).join(" "); }
  function onFallback(i) { var d = S.decision[i]; return d !== "" && d !== "feasible"; }
  // static map
  var gMap = el("g", {id: "map"}, bev);
  S.map.junctions.forEach(function (j) { el("polygon", {points: pts(j), fill: "#c9c9c9"}, gMap); });
  S.map.lanes.forEach(function (l) {
    el("polyline", {points: pts(l.pts), fill: "none", stroke: l.car ? "#c9c9c9" : "#e3ddd0",
      "stroke-width": l.w, "stroke-linejoin": "round"}, gMap);
  });
  S.map.lanes.forEach(function (l) {
    if (l.car) el("polyline", {points: pts(l.pts), fill: "none", stroke: "#ffffff", "stroke-width": 0.12,
      "stroke-dasharray": "2,2"}, gMap);
  });
  S.map.crosswalks.forEach(function (c) {
    el("polygon", {points: pts(c), fill: "#ffffff", stroke: "#999", "stroke-width": 0.2, "fill-opacity": 0.9,
      "class": "crosswalk"}, gMap);
  });
  var path = S.ego.map(function (e) { return [e[0], e[1]]; });
  el("polyline", {points: pts(path), fill: "none", stroke: "#1565c0", "stroke-width": 0.3, "stroke-opacity": 0.35,
    id: "egopath"}, bev);
  var gSignal = el("g", {id: "signal"}, bev);
  var SIGNAL_COLORS = {r: "#d32f2f", u: "#d32f2f", y: "#fbc02d", Y: "#fbc02d", G: "#2e7d32", g: "#66bb6a",
    s: "#d32f2f", w: "#d32f2f", "=": "#fb8c00", m: "#fb8c00", M: "#2e7d32", o: "#fbc02d", O: "#9e9e9e"};
  var gPlans = el("g", {id: "plans"}, bev), gAgents = el("g", {id: "agents"}, bev), gEgo = el("g", {id: "ego"}, bev);
  var planSteps = Object.keys(S.plans).map(Number).sort(function (a, b) { return a - b; });
  function box(parent, x, y, h, l, w, attrs) {
    attrs.x = (-l / 2).toFixed(2); attrs.y = (-w / 2).toFixed(2); attrs.width = l; attrs.height = w;
    attrs.transform = "translate(" + x + "," + y + ") rotate(" + (h * 180 / Math.PI).toFixed(1) + ")";
    return el("rect", attrs, parent);
  }
  // timeline
  var TW = 760, TH = 150, L = 44, R = 8, T = 10, B = 22, t0 = S.times[0], t1 = S.times[n - 1] || t0 + 1;
  var vmax = Math.max(1, Math.max.apply(null, S.ego.map(function (e) { return e[5]; })) * 1.1);
  function tx(t) { return L + (TW - L - R) * (t - t0) / Math.max(t1 - t0, 1e-6); }
  function ty(v) { return T + (TH - T - B) * (1 - v / vmax); }
  var dt = n > 1 ? S.times[1] - S.times[0] : 0.1;
  for (var i = 0; i < n; i++) {
    if (onFallback(i)) el("rect", {x: tx(S.times[i]), y: T, width: Math.max(1, tx(t0 + dt) - tx(t0)),
      height: TH - T - B, fill: "#ffcdd2", "class": "fb-step"}, tl);
  }
  el("line", {x1: L, y1: TH - B, x2: TW - R, y2: TH - B, stroke: "#444"}, tl);
  el("line", {x1: L, y1: T, x2: L, y2: TH - B, stroke: "#444"}, tl);
  [0, 0.5, 1].forEach(function (f) {
    var t = el("text", {x: L - 4, y: ty(vmax * f) + 4, "text-anchor": "end", "font-size": 10}, tl);
    t.textContent = (vmax * f).toFixed(0);
  });
  var lab = el("text", {x: 4, y: T + 8, "font-size": 10}, tl); lab.textContent = "m/s";
  for (var k = 0; k <= 5; k++) {
    var tt = t0 + (t1 - t0) * k / 5, tk = el("text", {x: tx(tt), y: TH - 6, "text-anchor": "middle", "font-size": 10}, tl);
    tk.textContent = tt.toFixed(1) + " s";
  }
  el("polyline", {points: S.ego.map(function (e, i) { return tx(S.times[i]).toFixed(1) + "," + ty(e[5]).toFixed(1); }).join(" "),
    fill: "none", stroke: "#1565c0", "stroke-width": 1.5, id: "speedline"}, tl);
  S.events.forEach(function (ev, j) {
    if (ev.time === null) return;
    el("line", {x1: tx(ev.time), x2: tx(ev.time), y1: T, y2: TH - B, stroke: "#c62828", "stroke-width": 1.5,
      "class": "event-mark"}, tl);
    var t = el("text", {x: tx(ev.time) + 3, y: T + 10 + 11 * j, "font-size": 10, fill: "#c62828"}, tl);
    t.textContent = ev.name;
  });
  var cursor = el("line", {x1: L, x2: L, y1: T, y2: TH - B, stroke: "#000", "stroke-width": 1}, tl);
  tl.addEventListener("click", function (e) {
    var r = tl.getBoundingClientRect(), t = t0 + (e.clientX - r.left - L) / (TW - L - R) * (t1 - t0);
    show(Math.max(0, Math.min(n - 1, Math.round((t - t0) / dt))));
  });
  // one frame
  function show(i) {
    scrub.value = i;
    var e = S.ego[i];
    bev.setAttribute("viewBox", (e[0] - VIEW_W / 2).toFixed(2) + " " + (e[1] - VIEW_H / 2).toFixed(2) + " " + VIEW_W + " " + VIEW_H.toFixed(2));
    while (gAgents.firstChild) gAgents.removeChild(gAgents.firstChild);
    S.agents[i].forEach(function (a) {
      var kind = S.agent_kind[a[0]];
      var r = box(gAgents, a[1], a[2], a[3], a[4], a[5], {fill: KIND_COLORS[kind] || "#8d8d8d", stroke: "#333",
        "stroke-width": 0.1, "class": "agent"});
      var t = el("title", {}, r); t.textContent = S.agent_ids[a[0]];
    });
    while (gEgo.firstChild) gEgo.removeChild(gEgo.firstChild);
    box(gEgo, e[0], e[1], e[2], e[3], e[4], {fill: onFallback(i) ? "#c62828" : "#1565c0", stroke: "#0d2a52",
      "stroke-width": 0.15, "class": "ego"});
    while (gSignal.firstChild) gSignal.removeChild(gSignal.firstChild);
    var sg = S.signal ? S.signal[i] : null;
    if (sg) el("line", {x1: sg[1], y1: sg[2], x2: sg[3], y2: sg[4], stroke: SIGNAL_COLORS[sg[0]] || "#9e9e9e",
      "stroke-width": 1.0, "class": "stopline"}, gSignal);
    while (gPlans.firstChild) gPlans.removeChild(gPlans.firstChild);
    var ps = null;
    for (var j = 0; j < planSteps.length && planSteps[j] <= i; j++) ps = planSteps[j];
    if (ps !== null) {
      var p = S.plans[ps];
      if (p.executed) el("polyline", {points: pts(p.executed), fill: "none", stroke: "#00a152", "stroke-width": 0.45,
        "class": "executed"}, gPlans);
      if (p.proposal) el("polyline", {points: pts(p.proposal), fill: "none", stroke: "#d81b60", "stroke-width": 0.35,
        "stroke-dasharray": "1.2,0.8", "class": "proposal"}, gPlans);
    }
    cursor.setAttribute("x1", tx(S.times[i])); cursor.setAttribute("x2", tx(S.times[i]));
    clock.textContent = "t = " + S.times[i].toFixed(1) + " s (step " + i + "/" + (n - 1) + ")";
    var d = S.decision[i] || "(no decision)", f = S.failed[i];
    status.textContent = "speed " + e[5].toFixed(1) + " m/s · next link: " + (sg ? sg[0] : "–") + " · decision: " + d + (f ? " · failed: " + f : "") +
      " · " + S.agents[i].length + " agents";
  }
  scrub.max = Math.max(0, n - 1);
  scrub.addEventListener("input", function () { show(+scrub.value); });
  var timer = null;
  play.addEventListener("click", function () {
    if (timer) { clearInterval(timer); timer = null; play.textContent = "▶ play"; return; }
    play.textContent = "❚❚ pause";
    timer = setInterval(function () {
      var i = +scrub.value + 1;
      if (i >= n) { clearInterval(timer); timer = null; play.textContent = "▶ play"; return; }
      show(i);
    }, 100);
  });
  var start = 0, m = /step=(\d+)/.exec(location.hash);
  if (m) start = Math.min(n - 1, +m[1]);
  else if (S.events.length && S.events[0].time !== null) start = Math.max(0, Math.round((S.events[0].time - t0) / dt));
  if (n) show(start);
  document.body.setAttribute("data-rendered", String(n));
})();
