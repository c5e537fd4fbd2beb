"""``report.html``: a run's figures, pictures and an interactive 3D view, in one file.

The page needs no network and no library: the meshes (simplified for the view by the
same vertex clustering as the pictures) are embedded as base64 float32/uint32 arrays,
and a small WebGL viewer of our own, inline, draws them (two-sided Lambert shading, a
restoration coloured by its signed distance to the intact surface on the pictures'
blue-white-red map with a colour bar in the scene's unit, the rims as black loops).
Drag turns the view, the wheel zooms, a double click resets it; a button per object
switches between them, all seen from one camera (the page opens on the first
restoration with an error map, or on the object its address names: ``report.html#damaged``).  The page sets ``data-status`` on its
body: ``drawn`` after the first frame, ``error: ...`` on any script error, ``no webgl``
where the browser has none (the tables and pictures are there either way).
"""
from __future__ import annotations

import base64
import html
import json

import numpy as np

from ..util import genus_words
from .atomic import atomic_path

VIEW_FACES = 60000      # faces per mesh in the 3D view (about 1.5 MB of the file each)


def _b64(a, dtype):
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def view(name, vertices, faces, quality=None, rims=()):
    """One object of the 3D view: its name, mesh arrays, vertex quality (or None) and
    rim loops ``(K, 3)``, as the page embeds them."""
    v = np.asarray(vertices, dtype=np.float32)
    out = {"name": str(name), "positions": _b64(v, np.float32), "indices": _b64(faces, np.uint32),
           "faces": int(len(faces)), "quality": None if quality is None else _b64(quality, np.float32),
           "rims": [_b64(np.asarray(r, dtype=np.float32), np.float32) for r in rims if len(r) >= 2]}
    return out


def fmt(x):
    if isinstance(x, bool) or x is None:
        return "" if x is None else ("yes" if x else "NO")
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def _table(head, rows):
    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(fmt(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


def _objects_table(report):
    rows = []
    for name, o in report.get("objects", {}).items():
        v = o.get("validation", {})
        rows.append([name, o.get("role"), v.get("ok"), v.get("volume"), v.get("area"), v.get("components"),
                     genus_words(v["genera"]) if v.get("genera") else v.get("genus"), v.get("faces"),
                     _seconds(o.get("seconds"))])
    return _table(["object", "role", "watertight", "volume", "area", "components", "genus",
                   "faces", "seconds"], rows)


def _seconds(s):
    """A time or a dict of times (the stages'), summed."""
    return sum(s.values()) if isinstance(s, dict) else s


def _methods_table(report, unit):
    rows = []
    u = f" ({unit})" if unit else ""
    for meth, m in report.get("methods", {}).items():
        pred = m.get("predicted_error") or {}
        rough = m.get("roughness_deg") or {}
        rows.append([m.get("chosen") or meth, m.get("valid"), m.get("hole_surface_rms"), m.get("hole_surface_max"),
                     pred.get("rms"), pred.get("max"), rough.get("mean"), m.get("components"), m.get("seconds")])
    return _table(["method", "valid", f"hole RMS{u}", f"hole max{u}", f"predicted RMS{u}", f"predicted max{u}",
                   "roughness (deg)", "components", "seconds"], rows) if rows else ""


def scene_sections(report, unit):
    """The tables of a scene run's report: its objects, and its restorations."""
    out = [("Objects", _objects_table(report))]
    methods = _methods_table(report, unit)
    return out + ([("Restorations", methods)] if methods else [])


def fill_sections(report):
    """The tables of ``volcsg fill``'s report (:meth:`FillReport.to_dict`): the result,
    and each hole."""
    v = report.get("validation", {})
    before, after = report.get("holes_before") or {}, report.get("holes_after") or {}
    rows = [["output watertight", v.get("ok")], ["holes before", before.get("count")],
            ["holes after", after.get("count")], ["volume", v.get("volume")], ["components", v.get("components")],
            ["genus (handles)", v.get("genus")], ["faces", v.get("faces")], ["mode", report.get("mode")],
            ["method", report.get("method")]]
    out = [("Fill", _table(["", ""], [r for r in rows if r[1] is not None]))]
    holes = [[h.get("id"), h.get("edges"), h.get("after"), h.get("patch"), h.get("left_open") or ""]
             for h in report.get("holes") or []]
    if holes:
        out.append(("Holes", _table(["hole", "boundary edges", "after", "patch", "left open because"], holes)))
    return out


def write_report_html(path, title, sections, views, pictures=(), unit="", lines=()):
    """Write ``report.html`` (atomically): ``title``, the ``lines`` of text under it, the
    3D ``views`` (:func:`view` of each object), the ``sections`` (``(heading, table
    html)``) and the ``pictures`` (PNG file names beside it)."""
    imgs = "".join(f'<figure><img src="{html.escape(p)}" alt="{html.escape(p)}"><figcaption>'
                   f'{html.escape(p)}</figcaption></figure>' for p in pictures)
    data = json.dumps({"views": views, "unit": unit or ""}).replace("</", "<\\/")
    tables = "".join(f"<h2>{html.escape(h)}</h2>{t}" for h, t in sections)
    page = PAGE.format(title=html.escape(title), lines="".join(f"<p>{html.escape(x)}</p>" for x in lines if x),
                       tables=tables, pictures=f"<h2>Pictures</h2>{imgs}" if imgs else "", data=data, script=SCRIPT)
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(page)


PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em; color: #222; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 90%; }}
th, td {{ border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }}
th:first-child, td:first-child {{ text-align: left; }}
#viewer {{ position: relative; width: 820px; }}
canvas {{ border: 1px solid #aaa; cursor: grab; background: #fff; }}
#buttons button {{ margin: 0 0.3em 0.3em 0; }} #buttons button.on {{ font-weight: bold; background: #dde; }}
#bar {{ position: absolute; right: 8px; top: 40px; width: 110px; font-size: 80%; text-align: center; display: none; }}
#bar .grad {{ width: 18px; height: 220px; margin: 4px auto;
  background: linear-gradient(to top, #053061, #4393c3, #f7f7f7, #d6604d, #67001f); }}
figure {{ display: inline-block; margin: 0 1em 1em 0; }} figure img {{ max-width: 800px; }}
</style></head>
<body data-status="loading">
<h1>{title}</h1>{lines}
<h2>3D view</h2>
<p>Drag to turn, wheel to zoom, double click to reset; the buttons switch the object.</p>
<div id="viewer"><div id="buttons"></div><canvas id="view" width="800" height="600"></canvas>
<div id="bar"><div id="bar-top"></div><div class="grad"></div><div id="bar-low"></div><div id="bar-label"></div></div></div>
{tables}
{pictures}
<script type="application/json" id="volcsg-data">{data}</script>
<script>{script}</script>
</body></html>
"""

SCRIPT = r"""
(function () {
"use strict";
var body = document.body;
window.addEventListener("error", function (e) { body.dataset.status = "error: " + e.message; });
var data = JSON.parse(document.getElementById("volcsg-data").textContent);
function decode(s, Type) {
  var bin = atob(s), bytes = new Uint8Array(bin.length);
  for (var i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return new Type(bytes.buffer);
}
var canvas = document.getElementById("view");
var gl = canvas.getContext("webgl", {antialias: true});
if (!gl || !gl.getExtension("OES_element_index_uint")) { body.dataset.status = "no webgl"; return; }
var STOPS = [[0.020, 0.188, 0.380], [0.263, 0.576, 0.765], [0.969, 0.969, 0.969],
             [0.839, 0.376, 0.302], [0.404, 0.0, 0.122]];
function colour(t) {            // t in [-1, 1] -> the pictures' blue-white-red map
  var x = Math.max(0, Math.min(1, (t + 1) / 2)) * (STOPS.length - 1), i = Math.min(Math.floor(x), STOPS.length - 2), f = x - i;
  return [0, 1, 2].map(function (k) { return STOPS[i][k] * (1 - f) + STOPS[i + 1][k] * f; });
}
var lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity], qmax = 0;
var objects = data.views.map(function (v) {
  var p = decode(v.positions, Float32Array), idx = decode(v.indices, Uint32Array);
  var q = v.quality ? decode(v.quality, Float32Array) : null;
  for (var i = 0; i < p.length; i++) { var k = i % 3; lo[k] = Math.min(lo[k], p[i]); hi[k] = Math.max(hi[k], p[i]); }
  if (q) for (var j = 0; j < q.length; j++) qmax = Math.max(qmax, Math.abs(q[j]));
  return {name: v.name, p: p, idx: idx, q: q, rims: v.rims.map(function (r) { return decode(r, Float32Array); })};
});
qmax = qmax || 1;
var centre = [0, 1, 2].map(function (k) { return (lo[k] + hi[k]) / 2; });
var radius = 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) || 1;
function normals(p, idx) {
  var n = new Float32Array(p.length);
  for (var t = 0; t < idx.length; t += 3) {
    var a = 3 * idx[t], b = 3 * idx[t + 1], c = 3 * idx[t + 2];
    var ux = p[b] - p[a], uy = p[b + 1] - p[a + 1], uz = p[b + 2] - p[a + 2];
    var vx = p[c] - p[a], vy = p[c + 1] - p[a + 1], vz = p[c + 2] - p[a + 2];
    var nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
    [a, b, c].forEach(function (o) { n[o] += nx; n[o + 1] += ny; n[o + 2] += nz; });
  }
  return n;
}
function buffer(target, arr) { var b = gl.createBuffer(); gl.bindBuffer(target, b); gl.bufferData(target, arr, gl.STATIC_DRAW); return b; }
objects.forEach(function (o) {
  var nv = o.p.length / 3, col = new Float32Array(3 * nv);
  for (var i = 0; i < nv; i++) {
    var c = o.q ? colour(o.q[i] / qmax) : [0.93, 0.89, 0.80];
    col[3 * i] = c[0]; col[3 * i + 1] = c[1]; col[3 * i + 2] = c[2];
  }
  o.buf = {p: buffer(gl.ARRAY_BUFFER, o.p), n: buffer(gl.ARRAY_BUFFER, normals(o.p, o.idx)),
           c: buffer(gl.ARRAY_BUFFER, col), i: buffer(gl.ELEMENT_ARRAY_BUFFER, o.idx)};
  o.rimBufs = o.rims.map(function (r) { return {b: buffer(gl.ARRAY_BUFFER, r), n: r.length / 3}; });
});
function shader(type, src) {
  var s = gl.createShader(type); gl.shaderSource(s, src); gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
  return s;
}
function program(vs, fs) {
  var pr = gl.createProgram(); gl.attachShader(pr, shader(gl.VERTEX_SHADER, vs));
  gl.attachShader(pr, shader(gl.FRAGMENT_SHADER, fs)); gl.linkProgram(pr);
  if (!gl.getProgramParameter(pr, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(pr));
  return pr;
}
var surf = program(
  "attribute vec3 p; attribute vec3 n; attribute vec3 c; uniform mat4 mv; uniform mat4 pr; varying vec3 vn; varying vec3 vc;" +
  "void main() { vn = mat3(mv) * n; vc = c; gl_Position = pr * mv * vec4(p, 1.0); }",
  "precision mediump float; varying vec3 vn; varying vec3 vc;" +
  "void main() { float l = abs(normalize(vn).z); gl_FragColor = vec4(vc * (0.3 + 0.7 * l), 1.0); }");
var line = program(
  "attribute vec3 p; uniform mat4 mv; uniform mat4 pr; void main() { gl_Position = pr * mv * vec4(p, 1.0); gl_Position.z -= 0.002 * gl_Position.w; }",
  "precision mediump float; void main() { gl_FragColor = vec4(0.0, 0.0, 0.0, 1.0); }");
var yaw, pitch, zoom, current = 0;
function reset() { yaw = 30 * Math.PI / 180; pitch = 40 * Math.PI / 180; zoom = 1; }   // the pictures' camera: elevation 50, azimuth -60
reset();
function matrices() {
  var cy = Math.cos(yaw), sy = Math.sin(yaw), cp = Math.cos(pitch), sp = Math.sin(pitch);
  // rotate about z (yaw), then about x (pitch); column-major for WebGL
  var r = [cy, -sy * cp, sy * sp, 0,  sy, cy * cp, -cy * sp, 0,  0, sp, cp, 0,  0, 0, 0, 1];
  var d = 3 * radius, t = [-centre[0], -centre[1], -centre[2]];
  var mv = r.slice();
  for (var k = 0; k < 3; k++) mv[12 + k] = r[k] * t[0] + r[4 + k] * t[1] + r[8 + k] * t[2];
  mv[14] -= d;
  var a = canvas.width / canvas.height, f = 1 / Math.tan(0.2) * zoom, near = d - 2 * radius, far = d + 2 * radius;
  near = Math.max(near, 1e-3 * d);
  var pr = [f / a, 0, 0, 0,  0, f, 0, 0,  0, 0, (far + near) / (near - far), -1,  0, 0, 2 * far * near / (near - far), 0];
  return {mv: mv, pr: pr};
}
function attrib(pr, name, buf) {
  var loc = gl.getAttribLocation(pr, name); if (loc < 0) return;
  gl.bindBuffer(gl.ARRAY_BUFFER, buf); gl.enableVertexAttribArray(loc); gl.vertexAttribPointer(loc, 3, gl.FLOAT, false, 0, 0);
}
function draw() {
  var o = objects[current], m = matrices();
  gl.viewport(0, 0, canvas.width, canvas.height);
  gl.clearColor(1, 1, 1, 1); gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT); gl.enable(gl.DEPTH_TEST);
  gl.useProgram(surf);
  gl.uniformMatrix4fv(gl.getUniformLocation(surf, "mv"), false, m.mv);
  gl.uniformMatrix4fv(gl.getUniformLocation(surf, "pr"), false, m.pr);
  attrib(surf, "p", o.buf.p); attrib(surf, "n", o.buf.n); attrib(surf, "c", o.buf.c);
  gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, o.buf.i);
  gl.drawElements(gl.TRIANGLES, o.idx.length, gl.UNSIGNED_INT, 0);
  for (var k = 0; k < 3; k++) gl.disableVertexAttribArray(k);
  gl.useProgram(line);
  gl.uniformMatrix4fv(gl.getUniformLocation(line, "mv"), false, m.mv);
  gl.uniformMatrix4fv(gl.getUniformLocation(line, "pr"), false, m.pr);
  o.rimBufs.forEach(function (r) { attrib(line, "p", r.b); gl.drawArrays(gl.LINE_LOOP, 0, r.n); });
  var bar = document.getElementById("bar");
  bar.style.display = o.q ? "block" : "none";
  var err = gl.getError();
  if (err !== gl.NO_ERROR) throw new Error("WebGL error " + err);
  if (body.dataset.status === "loading") body.dataset.status = "drawn";
}
var unit = data.unit ? " (" + data.unit + ")" : " (no unit)";
document.getElementById("bar-top").textContent = "+" + qmax.toPrecision(2);
document.getElementById("bar-low").textContent = "-" + qmax.toPrecision(2);
document.getElementById("bar-label").textContent = "distance to the intact surface" + unit;
var buttons = document.getElementById("buttons");
objects.forEach(function (o, i) {
  var b = document.createElement("button"); b.textContent = o.name + (o.q ? " (error map)" : "");
  b.onclick = function () { current = i; Array.prototype.forEach.call(buttons.children, function (c, j) { c.className = j === i ? "on" : ""; }); draw(); };
  buttons.appendChild(b);
});
// the object named by the address's #fragment, else the first with an error map
var wanted = decodeURIComponent(location.hash.slice(1));
objects.forEach(function (o, i) { if (o.name === wanted) current = i; });
if (!wanted || objects[current].name !== wanted) {
  for (var i = 0; i < objects.length; i++) if (objects[i].q) { current = i; break; }
}
if (buttons.children.length) buttons.children[current].className = "on";
var drag = null;
canvas.addEventListener("mousedown", function (e) { drag = [e.clientX, e.clientY]; });
window.addEventListener("mouseup", function () { drag = null; });
window.addEventListener("mousemove", function (e) {
  if (!drag) return;
  yaw += (e.clientX - drag[0]) * 0.01; pitch -= (e.clientY - drag[1]) * 0.01; drag = [e.clientX, e.clientY];
  requestAnimationFrame(draw);
});
canvas.addEventListener("wheel", function (e) { e.preventDefault(); zoom *= Math.exp(-e.deltaY * 0.001); requestAnimationFrame(draw); }, {passive: false});
canvas.addEventListener("dblclick", function () { reset(); draw(); });
if (objects.length) draw(); else body.dataset.status = "drawn";
})();
"""
