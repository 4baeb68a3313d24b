"""A self-contained interactive HTML viewer of an assembly (one file, opens offline from disk).

The page holds its data as JSON and a small canvas-2D renderer written here (no library, no
network): parts are drawn as points (depth-sorted, far points fogged with up to ``FOG`` = 12 % white) or,
when meshes are given, as flat-shaded triangles (painter's order), one colour per part: the same
colours as the PNGs and the list's swatches (near points are exactly the swatch colour, so parts
stay distinguishable). Steps
count from 0 as in ``poses.json`` and ``steps.png``: step k assembles part ``order[k]``.

Controls:

- drag: orbit (yaw around the vertical y axis, pitch); shift-drag or right-drag: pan; wheel: zoom;
  "reset view" (or a double click) restores the first view;
- a slider steps through the assembly order: at step k the parts ``order[0..k]`` are drawn and
  the part of step k is highlighted in 3D (bigger points; dark edges on meshes) and in the list;
- a view menu: prediction, ground truth, both overlaid (GT pale under the prediction) or side by
  side (GT options disabled when there is no GT);
- "meshes" draws the triangles instead of the points (disabled when no mesh was given);
- the part list: colour, name, step and error (part chamfer, or "n/a" without GT), a tick or a cross
  when the part is correct or not; click a row to hide or show that part;
- the summary: the overall metrics given (e.g. PA / SR / SCD).

Below 600 px width the list goes under the 3D view. For tests and scripts the page exposes
``window.spaViewer`` with ``setStep(k)``, ``setMode("pred" | "gt" | "overlay" | "side")``,
``setSurface("points" | "mesh")``, ``toggle(i)``, ``resetView()``, ``pan(dx, dy)``, and
``drawnPoints`` / ``drawnTriangles`` (drawn in the last frame), ``highlighted`` (the part of the
current step), ``hidden``, ``view`` (yaw, pitch, zoom, pan), ``step``, ``mode``, ``surface`` and
``errors`` (JS errors caught while drawing).
"""

from __future__ import annotations

import html
import json
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from spaformer.viz.render import part_colors

MAX_TRIANGLES = 60_000  # meshes with more triangles in all are left out of the page (points only)
FOG = 0.12  # the farthest points are mixed with this share of white (a depth cue that keeps the hue)

_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>__TITLE__</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>
body{margin:0;font:13px sans-serif;display:flex;height:100vh;background:#fafafa;color:#222}
#view{flex:1;position:relative;min-width:0}
canvas{width:100%;height:100%;display:block;cursor:grab;background:#fff;touch-action:none}
#side{width:320px;overflow:auto;padding:10px;border-left:1px solid #ddd;box-sizing:border-box}
table{border-collapse:collapse;width:100%}td,th{padding:2px 4px;text-align:left}
#parts tr{cursor:pointer}#parts tr:hover{background:#eee}
tr.later{opacity:.4}tr.off{opacity:.25;text-decoration:line-through}tr.current{outline:2px solid #333}
.sw{display:inline-block;width:12px;height:12px;border-radius:2px}
.ok{color:#1a7f37}.bad{color:#c62828}
label{display:block;margin:6px 0}input[type=range]{width:100%}
#summary{font-weight:bold;margin:6px 0}.tag{position:absolute;top:4px;font-size:12px;color:#555}
@media (max-width:600px){body{flex-direction:column;height:auto}#view{flex:none;height:62vh}
#side{width:100%;border-left:none;border-top:1px solid #ddd}}
</style></head><body>
<div id="view"><canvas id="canvas"></canvas><span class="tag" id="tagl" style="left:6px"></span>
<span class="tag" id="tagr" style="left:50%"></span></div>
<div id="side"><h3 style="margin:4px 0">__TITLE__</h3>
<div id="summary"></div>
<label><span id="steplabel"></span><input id="step" type="range" min="0" step="1"></label>
<label>view <select id="mode"><option value="pred">prediction</option><option value="gt">ground truth</option>
<option value="overlay">both, overlaid</option><option value="side">side by side</option></select>
<span id="gtnote"></span></label>
<label><input id="mesh" type="checkbox"> meshes <span id="meshnote"></span></label>
<button id="reset" type="button">reset view</button> <button id="all" type="button">show all parts</button>
<table><thead><tr><th></th><th>part</th><th>step</th><th>error</th><th></th></tr></thead>
<tbody id="parts"></tbody></table>
<p style="color:#777">drag: orbit &middot; shift-drag or right-drag: pan &middot; wheel: zoom &middot;
click a part: hide / show</p></div>
<script id="data" type="application/json">__DATA__</script>
<script>
(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("data").textContent);
  var P = data.parts.length, order = data.order;
  var FOG = __FOG__;
  var HOME = {yaw: -0.6, pitch: 0.35, zoom: 1.0, pan: [0, 0]};
  var state = {step: P - 1, mode: "pred", surface: "points", hidden: [], drawnPoints: 0, drawnTriangles: 0,
               errors: [], yaw: HOME.yaw, pitch: HOME.pitch, zoom: HOME.zoom, pan: [0, 0]};
  for (var h = 0; h < P; h++) { state.hidden.push(false); }
  var canvas = document.getElementById("canvas"), ctx = canvas.getContext("2d");
  var slider = document.getElementById("step"), modeSel = document.getElementById("mode");
  var meshBox = document.getElementById("mesh");
  slider.max = String(P - 1); slider.value = String(P - 1);
  if (!data.hasGT) {
    [].forEach.call(modeSel.options, function (o) { if (o.value !== "pred") { o.disabled = true; } });
    document.getElementById("gtnote").textContent = "(no ground truth)";
  }
  if (!data.hasMesh) {
    meshBox.disabled = true; document.getElementById("meshnote").textContent = "(points were given)";
  }
  var all = [];
  data.parts.forEach(function (p) { all = all.concat(p.pred); if (p.gt) { all = all.concat(p.gt); } });
  var lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  for (var i = 0; i < all.length; i += 3) {
    for (var a = 0; a < 3; a++) { lo[a] = Math.min(lo[a], all[i + a]); hi[a] = Math.max(hi[a], all[i + a]); }
  }
  var center = [0, 1, 2].map(function (a) { return (lo[a] + hi[a]) / 2; });
  var radius = Math.max(1e-9, Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) / 2);
  var rows = document.getElementById("parts");
  data.parts.forEach(function (p, i) {
    var tr = document.createElement("tr");
    var c = p.color.map(function (v) { return Math.round(v * 255); });
    var err = (p.error === null || p.error === undefined) ? "n/a" : p.error.toExponential(2);
    var mark = p.correct === null ? "" : (p.correct ? '<span class="ok" title="correct">&#10003;</span>' :
                                          '<span class="bad" title="wrong">&#10007;</span>');
    tr.innerHTML = '<td><span class="sw" style="background:rgb(' + c.join(",") + ')"></span></td>' +
      "<td></td><td>" + p.step + "</td><td>" + err + "</td><td>" + mark + "</td>";
    tr.children[1].textContent = p.name;
    tr.addEventListener("click", function () { toggle(i); });
    rows.appendChild(tr);
  });
  document.getElementById("summary").textContent = data.summary || "";
  function rgb(col, k, white) {  // colour * k, then mixed with white by `white` (0..1)
    return "rgb(" + [0, 1, 2].map(function (a) {
      var v = Math.min(1, Math.max(0, col[a] * k)); v = v + (1 - v) * white;
      return Math.round(v * 255);
    }).join(",") + ")";
  }
  function resize() {
    var r = canvas.getBoundingClientRect(), d = window.devicePixelRatio || 1;
    canvas.width = Math.max(1, Math.round(r.width * d));
    canvas.height = Math.max(1, Math.round(r.height * d));
  }
  function project(x, y, z, cam) {  // world -> [screen x, screen y, depth (towards the eye)]
    x -= center[0]; y -= center[1]; z -= center[2];
    var x1 = cam.cy * x + cam.sy * z, z1 = -cam.sy * x + cam.cy * z;  // yaw about y (up)
    var y2 = cam.cp * y - cam.sp * z1, z2 = cam.sp * y + cam.cp * z1;  // pitch about the screen x axis
    return [cam.ox + cam.f * x1, cam.oy - cam.f * y2, z2];
  }
  // items of one panel: [depth, kind (0 point, 1 triangle), part, pale, coords..., fog or light]
  function collect(items, which, pale, cam) {
    var shown = order.slice(0, state.step + 1), s = cam.s;
    shown.forEach(function (pi) {
      if (state.hidden[pi]) { return; }
      var part = data.parts[pi], mesh = state.surface === "mesh" ? part[which + "Mesh"] : null;
      if (mesh) {
        var v = mesh.v, f = mesh.f, pv = [];
        for (var j = 0; j < v.length; j += 3) { pv.push(project(v[j], v[j + 1], v[j + 2], cam)); }
        for (var t = 0; t < f.length; t += 3) {
          var A = pv[f[t]], B = pv[f[t + 1]], C = pv[f[t + 2]];
          var ux = B[0] - A[0], uy = B[1] - A[1], uz = B[2] - A[2], wx = C[0] - A[0], wy = C[1] - A[1],
              wz = C[2] - A[2];
          var nx = uy * wz - uz * wy, ny = uz * wx - ux * wz, nz = ux * wy - uy * wx;
          var n = Math.hypot(nx, ny, nz) || 1;
          var shade = 0.72 + 0.33 * Math.abs(nz / n);  // lit from the eye: faces seen edge-on darker
          items.push([(A[2] + B[2] + C[2]) / 3, 1, pi, pale, A, B, C, shade]);
        }
      } else {
        var xyz = part[which];
        for (var k = 0; k < xyz.length; k += 3) {
          var q = project(xyz[k], xyz[k + 1], xyz[k + 2], cam);
          // depth cue by fog: far points mixed with up to 12 % white, near ones the swatch colour itself
          items.push([q[2], 0, pi, pale, q[0], q[1], s, FOG * (1 - Math.max(0, Math.min(1, (q[2] / radius + 1) / 2)))]);
        }
      }
    });
  }
  function paint(items) {
    items.sort(function (a, b) { return a[0] - b[0]; });
    var current = order[state.step], nPts = 0, nTri = 0;
    for (var k = 0; k < items.length; k++) {
      var it = items[k], col = data.parts[it[2]].color, hot = it[2] === current;
      var point = it[1] === 0;  // points: it[7] is the fog; triangles: it[7] is the light
      ctx.fillStyle = rgb(col, point ? 1 : it[7], it[3] ? 0.65 : (point ? it[7] : 0));
      if (point) {
        var s = hot && !it[3] ? it[6] * 1.8 : it[6];  // the current step's part: bigger points, same colour
        ctx.fillRect(it[4] - s / 2, it[5] - s / 2, s, s);
        nPts++;
      } else {
        ctx.beginPath(); ctx.moveTo(it[4][0], it[4][1]); ctx.lineTo(it[5][0], it[5][1]); ctx.lineTo(it[6][0], it[6][1]);
        ctx.closePath(); ctx.fill();
        ctx.strokeStyle = hot && !it[3] ? "#111" : ctx.fillStyle; ctx.lineWidth = hot && !it[3] ? 1.2 : 0.5;
        ctx.stroke();
        nTri++;
      }
    }
    state.drawnPoints += nPts; state.drawnTriangles += nTri;
  }
  function camera(x0, w, H) {
    var m = Math.min(w, H);
    return {cy: Math.cos(state.yaw), sy: Math.sin(state.yaw), cp: Math.cos(state.pitch), sp: Math.sin(state.pitch),
            f: 0.45 * m * state.zoom / radius, ox: x0 + w / 2 + state.pan[0] * m, oy: H / 2 + state.pan[1] * m,
            s: Math.max(2, m / 160)};
  }
  function draw() {
    try {
      var W = canvas.width, H = canvas.height, side = state.mode === "side";
      ctx.fillStyle = "#ffffff"; ctx.fillRect(0, 0, W, H);
      state.drawnPoints = 0; state.drawnTriangles = 0;
      var items = [];
      if (side) {
        var half = W / 2, left = [], right = [];
        collect(left, "pred", false, camera(0, half, H));
        collect(right, "gt", false, camera(half, half, H));
        ctx.save(); ctx.beginPath(); ctx.rect(0, 0, half, H); ctx.clip(); paint(left); ctx.restore();
        ctx.save(); ctx.beginPath(); ctx.rect(half, 0, half, H); ctx.clip(); paint(right); ctx.restore();
        ctx.strokeStyle = "#ccc"; ctx.beginPath(); ctx.moveTo(half, 0); ctx.lineTo(half, H); ctx.stroke();
      } else {
        var cam = camera(0, W, H);
        if (state.mode === "overlay") { collect(items, "gt", true, cam); }
        collect(items, state.mode === "gt" ? "gt" : "pred", false, cam);
        paint(items);
      }
      var tags = {pred: ["prediction", ""], gt: ["ground truth", ""],
                  overlay: ["prediction over the ground truth (pale)", ""],
                  side: ["prediction", "ground truth"]}[state.mode];
      document.getElementById("tagl").textContent = tags[0];
      document.getElementById("tagr").textContent = tags[1];
      var trs = rows.children;
      for (var r = 0; r < P; r++) {
        var st = data.parts[r].step;
        trs[r].className = (st > state.step ? "later" : "") + (state.hidden[r] ? " off" : "") +
                           (st === state.step ? " current" : "");
      }
      var cur = data.parts[order[state.step]];
      document.getElementById("steplabel").textContent = "step " + state.step + ": " + cur.name + " (" +
        (state.step + 1) + " of " + P + " parts)";
    } catch (e) { state.errors.push(String(e)); throw e; }
  }
  function toggle(i) { state.hidden[i] = !state.hidden[i]; draw(); }
  function resetView() {
    state.yaw = HOME.yaw; state.pitch = HOME.pitch; state.zoom = HOME.zoom; state.pan = [0, 0]; draw();
  }
  function setMode(m) {
    if (["pred", "gt", "overlay", "side"].indexOf(m) < 0) { throw new Error("unknown mode " + m); }
    if (m !== "pred" && !data.hasGT) { throw new Error("no ground truth in this page"); }
    state.mode = m; modeSel.value = m; draw();
  }
  slider.addEventListener("input", function () { state.step = parseInt(slider.value, 10); draw(); });
  modeSel.addEventListener("change", function () { setMode(modeSel.value); });
  meshBox.addEventListener("change", function () { state.surface = meshBox.checked ? "mesh" : "points"; draw(); });
  document.getElementById("reset").addEventListener("click", resetView);
  document.getElementById("all").addEventListener("click", function () {
    for (var k = 0; k < P; k++) { state.hidden[k] = false; } draw();
  });
  var drag = null;
  canvas.addEventListener("contextmenu", function (e) { e.preventDefault(); });
  canvas.addEventListener("pointerdown", function (e) {
    drag = {x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button === 2};
    if (canvas.setPointerCapture) { try { canvas.setPointerCapture(e.pointerId); } catch (err) { /* synthetic */ } }
  });
  window.addEventListener("pointerup", function () { drag = null; });
  window.addEventListener("pointermove", function (e) {
    if (!drag) { return; }
    var dx = e.clientX - drag.x, dy = e.clientY - drag.y, m = Math.min(canvas.clientWidth, canvas.clientHeight) || 1;
    if (drag.pan || e.shiftKey) { state.pan = [state.pan[0] + dx / m, state.pan[1] + dy / m]; }
    else {
      state.yaw += dx * 0.01;
      state.pitch = Math.max(-1.55, Math.min(1.55, state.pitch + dy * 0.01));
    }
    drag.x = e.clientX; drag.y = e.clientY; draw();
  });
  canvas.addEventListener("dblclick", resetView);
  canvas.addEventListener("wheel", function (e) {
    e.preventDefault();
    state.zoom = Math.max(0.1, Math.min(20, state.zoom * Math.exp(-e.deltaY * 0.001)));
    draw();
  }, {passive: false});
  window.addEventListener("resize", function () { resize(); draw(); });
  window.spaViewer = {
    setStep: function (k) {
      state.step = Math.max(0, Math.min(P - 1, k)); slider.value = String(state.step); draw();
    },
    setMode: setMode,
    setSurface: function (s) {
      if (s === "mesh" && !data.hasMesh) { throw new Error("no meshes in this page"); }
      state.surface = s; meshBox.checked = s === "mesh"; draw();
    },
    toggle: toggle, resetView: resetView,
    pan: function (dx, dy) { state.pan = [state.pan[0] + dx, state.pan[1] + dy]; draw(); },
    get drawnPoints() { return state.drawnPoints; }, get drawnTriangles() { return state.drawnTriangles; },
    get highlighted() { return order[state.step]; }, get hidden() { return state.hidden.slice(); },
    get view() { return {yaw: state.yaw, pitch: state.pitch, zoom: state.zoom, pan: state.pan.slice()}; },
    get step() { return state.step; }, get mode() { return state.mode; }, get surface() { return state.surface; },
    errors: state.errors
  };
  resize(); draw();
})();
</script></body></html>
"""

Mesh = tuple[np.ndarray, np.ndarray]  # vertices (V, 3) float, faces (F, 3) int


def _flat(points: np.ndarray, decimals: int) -> list[float]:
    return np.round(np.asarray(points, dtype=np.float64).reshape(-1), decimals).tolist()


def _meshes(meshes: Sequence[Mesh | None] | None, p: int, name: str) -> list[Mesh | None] | None:
    """Checked meshes (None where a part has none); None when absent or above MAX_TRIANGLES in all."""
    if meshes is None:
        return None
    if len(meshes) != p:
        raise ValueError(f"viewer: {len(meshes)} {name} for {p} parts")
    out: list[Mesh | None] = []
    for i, m in enumerate(meshes):
        if m is None:
            out.append(None)
            continue
        v, f = np.asarray(m[0], dtype=np.float64), np.asarray(m[1], dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or not np.isfinite(v).all():
            raise ValueError(f"viewer: {name} {i} must be finite (V, 3) vertices and (F, 3) faces")
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise ValueError(f"viewer: {name} {i} has a face index outside its {len(v)} vertices")
        out.append((v, f))
    if all(m is None for m in out) or sum(len(m[1]) for m in out if m is not None) > MAX_TRIANGLES:
        return None
    return out


def format_metrics(metrics: Mapping[str, float | None]) -> str:
    """``{"PA": 62.5, "SR": 0.0, "SCD": 9.7}`` -> ``"PA 62.5% · SR 0.0% · SCD×1e3 9.700"``.

    Values are given as shown: percentages (one decimal, as ``assemble`` and ``demo`` print them)
    and ``SCD`` already multiplied by 1000 (three decimals, as the metric tables); None is left out."""
    words = []
    for key, value in metrics.items():
        if value is None:
            continue
        if key == "SCD":
            words.append(f"SCD×1e3 {value:.3f}")
        else:
            words.append(f"{key} {value:.1f}%")
    return " · ".join(words)


def viewer_html(
    parts: Sequence[np.ndarray] | np.ndarray,
    order: Sequence[int] | np.ndarray,
    *,
    names: Sequence[str] | None = None,
    gt_parts: Sequence[np.ndarray] | np.ndarray | None = None,
    errors: Sequence[float] | np.ndarray | None = None,
    correct: Sequence[bool] | np.ndarray | None = None,
    metrics: Mapping[str, float | None] | None = None,
    meshes: Sequence[Mesh | None] | None = None,
    gt_meshes: Sequence[Mesh | None] | None = None,
    title: str = "spaformer assembly",
    summary: str | None = None,
    decimals: int = 4,
) -> str:
    """The viewer page as a string.

    parts: P predicted parts (N_i, 3) in one frame (y up); order: permutation, ``order[k]`` = part
    of step k; gt_parts: P GT parts in the same frame, or None; errors: P part errors (chamfer) or
    None ("n/a"); correct: P flags (a tick or a cross per part; the caller applies the metric's
    threshold); metrics: overall numbers for the summary (:func:`format_metrics`: percentages, and
    ``SCD`` x1000); meshes / gt_meshes: P ``(vertices (V, 3), faces (F, 3))``
    or None per part, in the frame of ``parts`` / ``gt_parts`` (left out above ``MAX_TRIANGLES``);
    names: P part names (default "part i"); summary: a line shown after the metrics.
    """
    pred = [np.asarray(p, dtype=np.float64) for p in parts]
    p = len(pred)
    if p == 0:
        raise ValueError("viewer: no parts to show")
    for i, arr in enumerate(pred):
        if arr.ndim != 2 or arr.shape[1] != 3 or not np.isfinite(arr).all():
            raise ValueError(f"viewer: part {i} must be a finite (N, 3) array, got shape {arr.shape}")
    seq = np.asarray(order, dtype=np.int64).reshape(-1)
    if sorted(seq.tolist()) != list(range(p)):
        raise ValueError(f"viewer: order must be a permutation of 0..{p - 1}, got {seq.tolist()}")
    gt = None if gt_parts is None else [np.asarray(g, dtype=np.float64) for g in gt_parts]
    if gt is not None and len(gt) != p:
        raise ValueError(f"viewer: {len(gt)} ground-truth parts for {p} parts")
    for label, values in (("errors", errors), ("names", names), ("correct flags", correct)):
        if values is not None and len(values) != p:
            raise ValueError(f"viewer: {len(values)} {label} for {p} parts")
    pred_meshes, true_meshes = _meshes(meshes, p, "meshes"), _meshes(gt_meshes, p, "ground-truth meshes")
    if true_meshes is not None and gt is None:
        raise ValueError("viewer: ground-truth meshes need gt_parts")
    steps = np.empty(p, dtype=np.int64)
    steps[seq] = np.arange(p)
    colors = part_colors(p)

    def mesh_json(ms: list[Mesh | None] | None, i: int) -> dict | None:
        if ms is None or ms[i] is None:
            return None
        return {"v": _flat(ms[i][0], decimals), "f": ms[i][1].reshape(-1).tolist()}

    line = " · ".join(t for t in (format_metrics(metrics) if metrics else "", summary or "") if t)
    data = {
        "order": seq.tolist(),
        "hasGT": gt is not None,
        "hasMesh": pred_meshes is not None,
        "summary": line,
        "parts": [
            {
                "name": names[i] if names is not None else f"part {i}",
                "color": [round(float(c), 4) for c in colors[i]],
                "step": int(steps[i]),
                "pred": _flat(pred[i], decimals),
                "gt": _flat(gt[i], decimals) if gt is not None else None,
                "predMesh": mesh_json(pred_meshes, i),
                "gtMesh": mesh_json(true_meshes, i),
                "error": None if errors is None or not np.isfinite(errors[i]) else float(errors[i]),
                "correct": None if correct is None else bool(correct[i]),
            }
            for i in range(p)
        ],
    }
    # "</" cannot end the JSON script element early once escaped.
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    values = {"__TITLE__": html.escape(title), "__DATA__": payload, "__FOG__": repr(FOG)}
    return re.sub("__TITLE__|__DATA__|__FOG__", lambda m: values[m.group(0)], _PAGE)


def write_viewer(
    out_path: str | os.PathLike,
    parts: Sequence[np.ndarray] | np.ndarray,
    order: Sequence[int] | np.ndarray,
    **kwargs,
) -> Path:
    """Write :func:`viewer_html` to ``out_path`` (see it for the arguments); returns the path."""
    out = Path(out_path)
    out.write_text(viewer_html(parts, order, **kwargs), encoding="utf-8")
    return out
