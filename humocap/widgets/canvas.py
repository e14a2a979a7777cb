"""The editor's frame view: a JPEG frame with draggable handles of the humanoid's points.

One job: :class:`FrameCanvas`, an anywidget that shows the composited image (JPEG bytes,
``value``, as ``ipywidgets.Image``) and, over it, in the browser, one handle per point the
kernel sends (joints and H-Anim sites of ``Skeleton.point_names``): left points blue,
right points red, the centre line yellow; a point with a 2D target has a small cross at
the target and a line to it, and its residual (px) beside it; a pinned target is drawn
as a ring.  A handle follows the pointer at once, in the browser; the kernel hears of it
through :meth:`FrameCanvas.on_drag` callbacks (the moves coalesced: while one move is
being handled, only the latest waits, then a final ``release``).

Pixel convention: image pixels as in :mod:`humocap.camera` -- pixel centres at integer
coordinates, the top-left pixel covers ``[-0.5, 0.5]²``.  The browser maps a pointer at
CSS position ``x`` over an image drawn ``w`` CSS pixels wide (``width`` image pixels) to
``u = (x - left) · width / w - 0.5``, at any display scaling, and draws the handles in an
SVG whose view box is ``-0.5 -0.5 width height`` over the image.

Messages from the browser (``model.send``), each checked here before any callback runs:

* ``{"type": "drag", "point", "u", "v", "final", "seq"}``: a handle moved (``final``: the
  pointer was released).  Answered by ``{"type": "ack", "seq"}`` once handled, which
  lets the browser send the next (latest) position;
* ``{"type": "click", "u", "v"}``: a click on the image away from any handle;
* ``{"type": "action", "action", "point"}``: one of :data:`ACTIONS` from the handle's
  menu (right click) or the buttons under the image;
* ``{"type": "key", "command"}``: a keyboard shortcut (:data:`SHORTCUTS`) pressed while
  the canvas has the focus.

Besides the ack, the kernel sends ``{"type": "figure", "seq", "uv"}`` (:meth:`~FrameCanvas.show_figure`):
a drag move's fitted pose, before its render; the browser draws the handles there joined by
the :attr:`~FrameCanvas.bones` until an image answering that move comes.  The JPEG goes as a
binary buffer (not base64).  ``window.__hcTrace = []`` in the page collects the canvas's
events with their epoch ms, for profiling.

Showing an image: while a handle is dragged in the page, each new ``value`` (the editor's
drafts) is decoded by WebCodecs' ``ImageDecoder`` (off the main thread, no blob URL, no
``<img>`` load) and drawn on a ``<canvas>`` layer over the ``<img>``; an image older than one
already shown is dropped.  Any other image (and every image where ``ImageDecoder`` is
missing) goes to the ``<img>`` as a blob URL, and the layer is hidden once it has loaded.
The layer's ``data-shown`` is the number of the last image drawn on it, for tests.

A closed canvas (:meth:`FrameCanvas.close_view`) greys out, shows why, and ignores input.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Mapping

import numpy as np

try:
    import anywidget
    import traitlets
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError("humocap.widgets needs anywidget: pip install 'humocap[notebook]'") from exc

from ..body_terms import COLOR_LEGEND, side_of
from ..errors import HumocapError

__all__ = ["FrameCanvas", "ACTIONS", "SHORTCUTS", "COMMANDS"]

log = logging.getLogger(__name__)

#: What the handle menu and the buttons under the image do to the point they act on.
ACTIONS = ("pin", "unpin", "clear_target", "clear_targets", "flip")

#: Keyboard shortcuts while the canvas has the focus: (key, command, shown as, what it does).
#: A key is ``[ctrl+][shift+]KEY`` with KEY as ``KeyboardEvent.key`` (letters lower case;
#: Cmd counts as Ctrl).
SHORTCUTS = (
    ("ArrowRight", "next_frame", "→", "next frame"),
    ("ArrowLeft", "previous_frame", "←", "previous frame"),
    ("shift+ArrowRight", "next_key", "Shift+→", "next key"),
    ("shift+ArrowLeft", "previous_key", "Shift+←", "previous key"),
    ("k", "set_key", "K", "set key (record this frame's pose)"),
    ("ctrl+z", "undo", "Ctrl+Z", "undo"),
    ("ctrl+shift+z", "redo", "Ctrl+Shift+Z", "redo"),
    ("ctrl+y", "redo", "Ctrl+Y", "redo"),
    (" ", "play", "Space", "replay in real time (the player's own controls pause it)"),
    ("p", "pin", "P", "pin the selected handle's target"),
    ("u", "unpin", "U", "unpin it"),
    ("Delete", "clear_target", "Del", "clear its target"),
    ("f", "flip", "F", "flip the selected limb's depth"),
)

#: Every command a shortcut can send.
COMMANDS = tuple(dict.fromkeys(c for _, c, _, _ in SHORTCUTS))

_HELP = ("Drag a handle to move that joint; right-click a handle to pin, unpin or clear its target. "
         "Click the image first, then: " + "; ".join(f"{shown} {what}" for _, _, shown, what in SHORTCUTS))


def _finite(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise HumocapError(f"{what}: expected a finite number, got {value!r}")
    return float(value)


_ESM = r"""
const NS = 'http://www.w3.org/2000/svg';
const R_JOINT = 7, R_SITE = 4.5, CLICK_SLOP = 5, ACK_PATIENCE_MS = 1000;

function svg(tag, attrs, parent) {
  const e = document.createElementNS(NS, tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}
function html(tag, cls, parent, text) {
  const e = document.createElement(tag);
  if (cls) e.className = cls;
  if (text !== undefined) e.textContent = text;
  if (parent) parent.appendChild(e);
  return e;
}
// a test or a profile sets window.__hcTrace = [] to get the canvas's events, epoch ms
function trace(ev, extra) {
  const t = window.__hcTrace;
  if (t) t.push(Object.assign({ ev, t: performance.timeOrigin + performance.now() }, extra));
}
function keySpec(e) {
  let k = e.key;
  if (k.length === 1) k = k.toLowerCase();
  return (e.ctrlKey || e.metaKey ? 'ctrl+' : '') + (e.shiftKey && k !== ' ' ? 'shift+' : '') + k;
}

function render({ model, el }) {
  const root = html('div', 'hc-root', el);
  root.tabIndex = 0;
  root.setAttribute('data-lm-suppress-shortcuts', 'true');   // JupyterLab: our keys, not its
  const stage = html('div', 'hc-stage', root);
  const img = html('img', 'widget-image hc-image', stage);
  img.draggable = false;
  img.alt = 'video frame with the model';
  // while a handle is dragged the images (the drafts) are decoded off the main thread and
  // drawn here, over the <img>, which keeps the last full image (hidden once a newer loads)
  const layer = html('canvas', 'hc-draft', stage);
  const layerCtx = layer.getContext('2d', { alpha: false });
  img.addEventListener('load', () => {
    if (img.src === url && shownN <= imgN) layer.style.visibility = 'hidden';
  });
  const over = svg('svg', { class: 'hc-svg', preserveAspectRatio: 'none' }, stage);
  const gFigure = svg('g', { class: 'hc-figure' }, over);
  const gLines = svg('g', { class: 'hc-lines' }, over);
  const gHandles = svg('g', { class: 'hc-handles' }, over);
  const veil = html('div', 'hc-veil', stage);
  const menu = html('div', 'hc-menu', root);
  const bar = html('div', 'hc-bar', root);
  const selLabel = html('span', 'hc-selected', bar);
  const buttons = {};
  for (const [action, label, tip] of [['pin', 'Pin', 'keep this target while others are dragged (P)'],
                                      ['unpin', 'Unpin', 'let the fit move this point again (U)'],
                                      ['clear_target', 'Clear target', 'forget this point\'s target (Del)'],
                                      ['flip', 'Flip depth', 'the mirror solution of this limb (F)']]) {
    const b = html('button', 'hc-button', bar, label);
    b.title = tip;
    b.dataset.action = action;
    b.addEventListener('click', () => act(action, model.get('selected')));
    buttons[action] = b;
  }
  const sitesBox = html('label', 'hc-sites', bar);
  const sitesCheck = html('input', '', sitesBox);
  sitesCheck.type = 'checkbox';
  sitesCheck.checked = true;
  sitesBox.appendChild(document.createTextNode(' sites'));
  sitesCheck.addEventListener('change', () => root.classList.toggle('hc-nosites', !sitesCheck.checked));
  const legend = html('span', 'hc-legend', bar);
  legend.title = 'the colours of the handles, the stick figure and the mesh';
  for (const [hex, text] of model.get('legend') || []) {
    const item = html('span', '', legend);
    html('span', 'hc-swatch', item).style.background = hex;
    item.appendChild(document.createTextNode(text));
  }
  const help = html('span', 'hc-help', bar, '?');
  const depth = svg('svg', { class: 'hc-depth', viewBox: '0 0 160 160' }, bar);
  depth.appendChild(svg('title', {})).textContent = 'seen from above: the camera is below, depth goes up';

  let W = 1, H = 1, url = null, oldUrl = null;
  let imageN = 0, imgN = 0, shownN = 0;   // images received; the last sent to the <img>, drawn on the layer
  let lastValue = null;
  const views = new Map();               // point name -> its SVG elements
  let points = [], heldSeq = -1, held = null;
  let live = null;                       // {seq, uv}: a drag move's fitted pose, before its image
  const boneViews = [];
  let drag = null, press = null, seq = 0, inflight = null, pending = false, timer = null;

  const enabled = () => model.get('enabled');
  const pxPerCss = () => { const r = stage.getBoundingClientRect(); return r.width > 0 ? W / r.width : 1; };
  const toImage = (e) => {
    const r = stage.getBoundingClientRect();
    return [(e.clientX - r.left) * W / r.width - 0.5, (e.clientY - r.top) * H / r.height - 0.5];
  };

  function layout() {
    const size = model.get('size') || [1, 1];
    W = size[0]; H = size[1];
    over.setAttribute('viewBox', `-0.5 -0.5 ${W} ${H}`);
    stage.style.maxWidth = `${model.get('max_width') || W}px`;
    stage.style.aspectRatio = `${W} / ${H}`;
  }
  function showImage() {
    const value = model.get('value');
    if (!value || !value.byteLength || value === lastValue) return;
    lastValue = value;
    const n = ++imageN;
    if (drag && typeof ImageDecoder === 'function' && !window.__hcNoLayer) showDraft(value, n);   // (a profile's A/B)
    else toImg(value, n);
  }
  function toImg(value, n) {
    const next = URL.createObjectURL(new Blob([value], { type: 'image/jpeg' }));
    if (oldUrl) URL.revokeObjectURL(oldUrl);   // two back: the one shown now stays valid
    oldUrl = url; url = next; imgN = n;
    img.src = next;
    trace('value', { src: next, bytes: value.byteLength, n });
  }
  // A drag's image: decoded by WebCodecs (no blob URL, no <img> load), drawn on the layer if
  // nothing newer came meanwhile (stale frames are dropped), on screen at the next frame.
  async function showDraft(value, n) {
    trace('value', { bytes: value.byteLength, n, draft: true });
    let frame = null;
    try {
      const decoder = new ImageDecoder({ data: value, type: 'image/jpeg' });
      try { frame = (await decoder.decode()).image; } finally { decoder.close(); }
    } catch (err) {
      trace('draft_error', { n, error: String(err) });
    }
    if (frame) trace('decoded', { n });
    if (n < shownN || n < imgN) { if (frame) frame.close(); return; }   // a newer one is shown
    if (!frame) { toImg(value, n); return; }
    const w = frame.displayWidth, h = frame.displayHeight;
    if (layer.width !== w || layer.height !== h) { layer.width = w; layer.height = h; }
    layerCtx.drawImage(frame, 0, 0);
    frame.close();
    shownN = n;
    layer.style.visibility = 'visible';
    layer.dataset.shown = n;                 // for tests: the last image drawn on the layer
    trace('drawn', { n });
    requestAnimationFrame(() => trace('shown', { n }));
  }
  function shownAt(p, i) {
    if (drag && drag.name === p.name) return [drag.u, drag.v];
    if (held && held.name === p.name && heldSeq < held.seq) return [held.u, held.v];
    if (live && live.uv[i] !== null && live.uv[i] !== undefined) return live.uv[i];
    return [p.u, p.v];
  }
  function drawFigure(at) {               // the live pose's stick figure, until its image shows it
    const bones = live ? (model.get('bones') || []) : [];
    while (boneViews.length < bones.length) boneViews.push(svg('line', { class: 'hc-bone' }, gFigure));
    boneViews.forEach((l, k) => {
      const b = bones[k], a = b && at[b[0]], c = b && at[b[1]];
      if (!a || !c || a[0] === null || c[0] === null) { l.style.display = 'none'; return; }
      l.style.display = '';
      l.setAttribute('x1', a[0]); l.setAttribute('y1', a[1]); l.setAttribute('x2', c[0]); l.setAttribute('y2', c[1]);
      l.setAttribute('class', `hc-bone hc-${points[b[1]] ? points[b[1]].side : 'centre'}`);
    });
  }
  function draw() {
    const k = pxPerCss();
    const seen = new Set();
    const selected = model.get('selected');
    const at = [];
    points.forEach((p, i) => at.push(p.u === null ? [null, null] : shownAt(p, i)));
    drawFigure(at);
    points.forEach((p, i) => {
      seen.add(p.name);
      let v = views.get(p.name);
      if (!v) {
        const g = svg('g', { class: 'hc-handle', 'data-name': p.name }, gHandles);
        v = { g, dot: svg('circle', { class: 'hc-dot' }, g), res: svg('text', { class: 'hc-res' }, g),
              tip: svg('title', {}, g), line: svg('line', { class: 'hc-tline' }, gLines),
              cross: svg('path', { class: 'hc-cross' }, gLines) };
        v.g.addEventListener('pointerdown', (e) => grab(e, p.name));
        v.g.addEventListener('contextmenu', (e) => openMenu(e, p.name));
        views.set(p.name, v);
      }
      const [u, vv] = at[i];
      const hidden = u === null;
      v.g.style.display = hidden ? 'none' : '';
      v.g.setAttribute('class', `hc-handle hc-${p.side}${p.site ? ' hc-site' : ''}${p.pinned ? ' hc-pinned' : ''}`
                       + `${p.target ? ' hc-has-target' : ''}${p.name === selected ? ' hc-sel' : ''}`);
      const target = (drag && drag.name === p.name) || (held && held.name === p.name && heldSeq < held.seq)
        ? [u, vv] : p.target;
      if (!hidden) {
        v.dot.setAttribute('cx', u); v.dot.setAttribute('cy', vv);
        v.dot.setAttribute('r', (p.site ? R_SITE : R_JOINT) * k);
        v.g.dataset.u = u; v.g.dataset.v = vv;
        v.res.setAttribute('x', u + 9 * k); v.res.setAttribute('y', vv - 7 * k);
        v.res.setAttribute('font-size', 11 * k);
        v.res.textContent = p.residual === null || p.residual === undefined ? '' : `${p.residual.toFixed(1)}`;
        v.dot.style.opacity = p.confidence == null ? '' : `${0.35 + 0.65 * p.confidence}`;
      }
      v.tip.textContent = `${p.name}${p.target ? ` · target${p.pinned ? ' (pinned)' : ''}` : ''}`
        + (p.residual === null || p.residual === undefined ? '' : ` · ${p.residual.toFixed(1)} px from it`)
        + (p.confidence == null ? '' : ` · detector ${p.confidence.toFixed(2)}`);
      const showT = !hidden && !!target;
      v.line.style.display = v.cross.style.display = showT ? '' : 'none';
      if (showT) {
        const [tu, tv] = target, c = 4 * k;
        v.line.setAttribute('x1', u); v.line.setAttribute('y1', vv);
        v.line.setAttribute('x2', tu); v.line.setAttribute('y2', tv);
        v.cross.setAttribute('d', `M${tu - c} ${tv - c}L${tu + c} ${tv + c}M${tu - c} ${tv + c}L${tu + c} ${tv - c}`);
        v.line.setAttribute('class', `hc-tline hc-${p.side}`);
        v.cross.setAttribute('class', `hc-cross hc-${p.side}`);
        v.g.dataset.tu = tu; v.g.dataset.tv = tv;
      } else { delete v.g.dataset.tu; delete v.g.dataset.tv; }
    });
    for (const [name, v] of views) {
      if (!seen.has(name)) { v.g.remove(); v.line.remove(); v.cross.remove(); views.delete(name); }
    }
    selLabel.textContent = selected ? selected : 'no handle selected';
    for (const b of Object.values(buttons)) b.disabled = !selected || !enabled();
  }
  function drawDepth() {
    while (depth.childNodes.length > 1) depth.removeChild(depth.lastChild);
    const d = model.get('depth') || {};
    const sets = [d.points, d.preview].filter(s => s && s.length);
    if (!sets.length) return;
    let x0 = Infinity, x1 = -Infinity, z0 = Infinity, z1 = -Infinity;
    for (const s of sets) {
      for (const q of s) {
        if (!q) continue;
        x0 = Math.min(x0, q[0]); x1 = Math.max(x1, q[0]); z0 = Math.min(z0, q[1]); z1 = Math.max(z1, q[1]);
      }
    }
    const span = Math.max(x1 - x0, z1 - z0, 0.5), s = 140 / span;
    const cx = (x0 + x1) / 2, cz = (z0 + z1) / 2;
    const at = q => [80 + (q[0] - cx) * s, 80 - (q[1] - cz) * s];
    const bones = (pts, cls) => {
      (d.parents || []).forEach((par, j) => {
        if (par < 0 || !pts[j] || !pts[par]) return;
        const [a, b] = [at(pts[par]), at(pts[j])];
        const side = (d.sides || [])[j] || 'centre';
        svg('line', { x1: a[0], y1: a[1], x2: b[0], y2: b[1], class: `${cls} hc-${side}` }, depth);
      });
    };
    if (d.preview) bones(d.preview, 'hc-dbone hc-preview');
    bones(d.points, 'hc-dbone');
    const t = svg('text', { x: 4, y: 156, class: 'hc-dlabel' }, depth);
    t.textContent = d.label || '';
  }

  function act(action, name) {
    if (!enabled()) return;
    menu.style.display = 'none';
    model.send({ type: 'action', action, point: name || '' });
  }
  function select(name) {
    if (model.get('selected') !== name) { model.set('selected', name); model.save_changes(); }
  }
  function send(final) {
    const msg = { type: 'drag', point: drag.name, u: drag.u, v: drag.v, final, seq: ++seq };
    const now = performance.now();
    if (!final && inflight && now - inflight.t < ACK_PATIENCE_MS) {   // latest wins: sent on the ack
      pending = true; seq--;
      if (!timer) timer = setTimeout(() => { timer = null; if (pending && drag) { inflight = null; send(false); } },
                                     ACK_PATIENCE_MS);
      return;
    }
    pending = false;
    inflight = { seq: msg.seq, t: now };
    if (final) held = { name: drag.name, u: drag.u, v: drag.v, seq: msg.seq };
    over.dataset.sent = msg.seq;              // for tests: the last move sent, and answered (data-seq)
    model.send(msg);
    trace('send', { seq: msg.seq, final });
  }
  function grab(e, name) {
    if (!enabled() || e.button !== 0) return;
    e.preventDefault(); e.stopPropagation();
    root.focus({ preventScroll: true });
    menu.style.display = 'none';
    const p = points.find(q => q.name === name);
    if (!p || p.u === null) return;
    const [u, v] = toImage(e), [hu, hv] = shownAt(p, points.indexOf(p));
    drag = { name, id: e.pointerId, du: hu - u, dv: hv - v, u: hu, v: hv, moved: false };
    held = null;
    over.setPointerCapture(e.pointerId);
    select(name);
    draw();
  }
  over.addEventListener('pointerdown', (e) => {
    if (!enabled() || e.button !== 0 || drag) return;
    root.focus({ preventScroll: true });
    menu.style.display = 'none';
    press = { x: e.clientX, y: e.clientY, id: e.pointerId };
  });
  over.addEventListener('pointermove', (e) => {
    if (!drag || e.pointerId !== drag.id) return;
    trace('move');
    const [u, v] = toImage(e);
    drag.u = u + drag.du; drag.v = v + drag.dv; drag.moved = true;
    draw();                                   // at once, in the browser
    send(false);
  });
  const release = (e) => {
    if (drag && e.pointerId === drag.id) {
      if (drag.moved) { const [u, v] = toImage(e); drag.u = u + drag.du; drag.v = v + drag.dv; send(true); }
      try { over.releasePointerCapture(e.pointerId); } catch (err) { /* already released */ }
      drag = null; draw();
      return;
    }
    if (press && e.pointerId === press.id && e.type === 'pointerup' && enabled()
        && Math.hypot(e.clientX - press.x, e.clientY - press.y) <= CLICK_SLOP) {
      const [u, v] = toImage(e);
      model.send({ type: 'click', u, v });
    }
    press = null;
  };
  over.addEventListener('pointerup', release);
  over.addEventListener('pointercancel', release);
  function openMenu(e, name) {
    e.preventDefault(); e.stopPropagation();
    if (!enabled()) return;
    select(name);
    menu.textContent = '';
    html('div', 'hc-menu-title', menu, name);
    const p = points.find(q => q.name === name) || {};
    for (const [action, label, ok] of [['pin', 'Pin target', p.target && !p.pinned], ['unpin', 'Unpin', p.pinned],
                                       ['clear_target', 'Clear target', p.target], ['flip', 'Flip depth', true],
                                       ['clear_targets', 'Clear all targets', true]]) {
      const item = html('button', 'hc-menu-item', menu, label);
      item.dataset.action = action;
      item.disabled = !ok;
      item.addEventListener('click', () => act(action, name));
    }
    const r = root.getBoundingClientRect();
    menu.style.left = `${e.clientX - r.left}px`; menu.style.top = `${e.clientY - r.top}px`;
    menu.style.display = 'block';
  }
  root.addEventListener('keydown', (e) => {
    if (!enabled()) return;
    if (e.key === 'Escape') { menu.style.display = 'none'; return; }
    const spec = keySpec(e);
    const hit = (model.get('keymap') || []).find(([k]) => k === spec);
    if (!hit) return;
    e.preventDefault(); e.stopPropagation();
    model.send({ type: 'key', command: hit[1] });
  });
  root.addEventListener('pointerdown', (e) => { if (!menu.contains(e.target)) menu.style.display = 'none'; });

  function state() {
    const on = enabled();
    root.classList.toggle('hc-closed', !on);
    veil.textContent = on ? '' : model.get('notice');
    veil.style.display = on ? 'none' : 'flex';
    if (!on) { drag = null; live = null; menu.style.display = 'none'; }
    help.title = model.get('help');
    root.title = on ? '' : model.get('notice');
    draw();
  }
  function takePoints() {
    showImage();                             // an image in the same message first: its decode starts
    const h = model.get('handles') || {};
    points = h.points || [];
    heldSeq = h.seq === undefined ? -1 : h.seq;
    trace('handles', { seq: heldSeq });
    over.dataset.seq = heldSeq;
    if (held && heldSeq >= held.seq) held = null;
    if (live && heldSeq >= live.seq) live = null;      // the image shows that pose now
    draw();
  }
  model.on('msg:custom', (m) => {
    if (m && m.type === 'ack') trace('ack', { seq: m.seq });
    if (m && m.type === 'figure' && m.seq > heldSeq && (!live || m.seq >= live.seq)
        && Array.isArray(m.uv) && m.uv.length === points.length) {
      live = { seq: m.seq, uv: m.uv };
      over.dataset.figure = m.seq;            // for tests: the last move drawn by the browser
      draw();
      trace('figure', { seq: m.seq });
      requestAnimationFrame(() => trace('figure_frame', { seq: m.seq }));
    }
    if (m && m.type === 'ack' && inflight && m.seq >= inflight.seq) {
      inflight = null;
      if (pending && drag) send(false);
    }
  });
  const onSize = () => { layout(); draw(); };
  const onValue = () => showImage();
  model.on('change:size', onSize); model.on('change:max_width', onSize);
  model.on('change:value', onValue);
  model.on('change:handles', takePoints);
  model.on('change:selected', draw);
  model.on('change:depth', drawDepth);
  model.on('change:enabled', state); model.on('change:notice', state); model.on('change:help', state);
  const ro = new ResizeObserver(() => draw());
  ro.observe(stage);
  layout(); showImage(); takePoints(); drawDepth(); state();
  return () => {
    ro.disconnect();
    for (const u of [url, oldUrl]) if (u) URL.revokeObjectURL(u);
  };
}
export default { render };
"""

_CSS = """
.hc-root { position: relative; outline: none; max-width: 100%; }
.hc-root:focus-visible .hc-stage, .hc-root:focus .hc-stage { box-shadow: 0 0 0 2px #2d7be5; }
.hc-stage { position: relative; width: 100%; line-height: 0; user-select: none; touch-action: none; }
.hc-image { display: block; width: 100%; height: 100%; margin: 0; padding: 0; border: 0; }
.hc-draft { position: absolute; left: 0; top: 0; width: 100%; height: 100%; pointer-events: none; visibility: hidden; }
.hc-svg { position: absolute; left: 0; top: 0; width: 100%; height: 100%; overflow: visible; cursor: crosshair; }
.hc-handle { cursor: grab; }
.hc-dot { fill-opacity: 0.35; stroke-width: 2px; vector-effect: non-scaling-stroke; }
.hc-site .hc-dot { fill-opacity: 0.2; stroke-width: 1.5px; }
.hc-has-target .hc-dot { fill-opacity: 0.75; }
.hc-pinned .hc-dot { stroke: #fff; stroke-width: 3.5px; fill-opacity: 0.95; }
.hc-handle.hc-sel .hc-dot { stroke: #fff; stroke-dasharray: 3 2; }
.hc-pinned.hc-left .hc-dot, .hc-pinned.hc-right .hc-dot, .hc-pinned.hc-centre .hc-dot { stroke: #fff; }
.hc-tline { stroke-width: 1px; stroke-dasharray: 4 3; vector-effect: non-scaling-stroke; fill: none; }
.hc-cross { stroke-width: 2px; vector-effect: non-scaling-stroke; fill: none; }
.hc-lines, .hc-figure { pointer-events: none; }
.hc-bone { stroke-width: 3px; stroke-linecap: round; vector-effect: non-scaling-stroke; fill: none; opacity: 0.9; }
.hc-res { fill: #fff; paint-order: stroke; stroke: #000; stroke-width: 2px; font-family: sans-serif;
          pointer-events: none; }
.hc-nosites .hc-site { display: none; }
.hc-veil { position: absolute; inset: 0; display: none; align-items: center; justify-content: center;
           background: rgba(90, 90, 90, 0.55); color: #fff; font: bold 18px sans-serif; line-height: 1.3;
           text-align: center; }
.hc-closed .hc-stage { filter: grayscale(1); }
.hc-closed .hc-svg, .hc-closed .hc-bar { pointer-events: none; opacity: 0.5; }
.hc-bar { display: flex; align-items: center; gap: 6px; flex-wrap: wrap; padding: 3px 0; font: 12px sans-serif;
          line-height: 1.4; }
.hc-selected { min-width: 9em; font-family: monospace; }
.hc-button, .hc-menu-item { font: 12px sans-serif; padding: 1px 6px; cursor: pointer; }
.hc-help { display: inline-block; width: 1.4em; height: 1.4em; border-radius: 50%; background: #ddd; text-align: center;
           cursor: help; font-weight: bold; }
.hc-depth { width: 96px; height: 96px; border: 1px solid #ccc; background: #333; margin-left: auto; }
.hc-dbone { stroke-width: 2px; }
.hc-preview { stroke-dasharray: 3 2; opacity: 0.7; }
.hc-dlabel { font: 10px sans-serif; fill: #eee; }
.hc-legend { display: inline-flex; gap: 6px; align-items: center; }
.hc-swatch { display: inline-block; width: 0.8em; height: 0.8em; border-radius: 50%; margin-right: 2px;
             vertical-align: -1px; }
.hc-menu { position: absolute; display: none; z-index: 10; background: #fff; border: 1px solid #999;
           box-shadow: 2px 2px 6px rgba(0,0,0,.3); padding: 3px; line-height: 1.4; }
.hc-menu-title { font: bold 11px monospace; padding: 2px 4px; }
.hc-menu-item { display: block; width: 100%; text-align: left; border: 0; background: none; }
.hc-menu-item:hover:not(:disabled) { background: #e6efff; }
"""


# the sides' colours: the legend's (humocap.body_terms), as the stick figure and the mesh
_CSS += "".join(f".hc-{e.side} .hc-dot, .hc-{e.side}.hc-cross, .hc-{e.side}.hc-tline, .hc-dbone.hc-{e.side}, "
                f".hc-bone.hc-{e.side} "
                f"{{ fill: {e.hex}; stroke: {e.hex}; }}\n" for e in COLOR_LEGEND)


class FrameCanvas(anywidget.AnyWidget):
    """The frame view with handles (see the module documentation).

    Parameters
    ----------
    width, height : int
        The image's size in pixels (the JPEGs shown must have it).
    max_width : int, optional
        Widest it is drawn, CSS pixels (default ``width``); it shrinks to fit its column.

    Attributes (synced with the browser)
    ------------------------------------
    value : bytes
        The JPEG shown.
    handles : dict
        ``{"seq": n, "points": [...]}`` as set by :meth:`show_points`.
    selected : str
        The handle last grabbed or picked from a menu (``""``: none); the kernel may set it.
    depth : dict
        The top view beside the buttons (:meth:`show_depth`).
    bones : list
        ``[[parent, child], ...]``, indices into the points shown: the lines of the stick
        figure that :meth:`show_figure` draws (:meth:`set_bones`).
    enabled : bool
        False once :meth:`close_view` ran: greyed out, input ignored.
    """

    _esm = _ESM
    _css = _CSS
    value = traitlets.Bytes(b"").tag(sync=True)
    size = traitlets.List(traitlets.Int(), default_value=[1, 1]).tag(sync=True)
    max_width = traitlets.Int(0).tag(sync=True)
    handles = traitlets.Dict().tag(sync=True)
    selected = traitlets.Unicode("").tag(sync=True)
    depth = traitlets.Dict().tag(sync=True)
    enabled = traitlets.Bool(True).tag(sync=True)
    notice = traitlets.Unicode("").tag(sync=True)
    help = traitlets.Unicode(_HELP).tag(sync=True)
    keymap = traitlets.List().tag(sync=True)
    legend = traitlets.List().tag(sync=True)
    bones = traitlets.List().tag(sync=True)

    def __init__(self, width: int, height: int, *, max_width: int | None = None, **kwargs):
        w, h = (int(_finite(x, name)) for x, name in ((width, "width"), (height, "height")))
        if w < 1 or h < 1:
            raise HumocapError(f"FrameCanvas: expected a size of at least 1×1 pixels, got {width}×{height}")
        super().__init__(size=[w, h], max_width=int(max_width or w),
                         keymap=[[key, command] for key, command, _, _ in SHORTCUTS],
                         legend=[[e.hex, e.text] for e in COLOR_LEGEND], **kwargs)
        self._callbacks: dict[str, list[Callable]] = {"drag": [], "click": [], "action": [], "key": []}
        self._names: tuple[str, ...] = ()
        self.drag_seq = -1               # the last drag message handled (its "seq")
        self.on_msg(lambda _w, content, _buffers: self.handle_message(content))

    # ------------------------------------------------------------------ kernel → browser
    @property
    def width(self) -> int:
        return self.size[0]

    @property
    def height(self) -> int:
        return self.size[1]

    def show_points(self, names: Iterable[str], uv, *, sites: Iterable[str] = (),
                    targets: Mapping[str, tuple[float, float]] | None = None, pinned: Iterable[str] = (),
                    residuals: Mapping[str, float] | None = None,
                    confidence: Mapping[str, float] | None = None, seq: int = -1) -> None:
        """Draw a handle per point.

        ``uv`` is ``(P, 2)`` image pixels in ``names`` order (a NaN row: not drawn, e.g.
        behind the camera); ``targets`` point → ``(u, v)`` image pixels; ``residuals``
        point → px; ``confidence`` point → the detector's confidence in 0–1 (a fainter
        handle, and the number in its tooltip); ``seq``: the last drag message these
        positions answer (while the browser holds a released handle at its drop point until
        then).
        """
        names = tuple(names)
        arr = np.asarray(uv, dtype=float)
        if arr.shape != (len(names), 2):
            raise HumocapError(f"uv: expected shape ({len(names)}, 2) (one pixel position per point), got {arr.shape}")
        sites, pinned, targets, residuals = set(sites), set(pinned), dict(targets or {}), dict(residuals or {})
        confidence = dict(confidence or {})
        unknown = sorted((set(targets) | pinned | set(residuals) | set(confidence)) - set(names))
        if unknown:
            raise HumocapError(f"show_points: {', '.join(map(repr, unknown))} are not among the points shown")
        bad = sorted(p for p, c in confidence.items() if not (isinstance(c, (int, float)) and 0.0 <= c <= 1.0))
        if bad:
            raise HumocapError(f"show_points: confidence of {', '.join(map(repr, bad))}: expected a number in 0–1")
        out = []
        for name, (u, v) in zip(names, arr):
            ok = bool(np.isfinite(u) and np.isfinite(v))
            t = targets.get(name)
            r = residuals.get(name)
            out.append({"name": name, "u": round(float(u), 2) if ok else None, "v": round(float(v), 2) if ok else None,
                        "side": side_of(name), "site": name in sites,
                        "target": [round(float(t[0]), 2), round(float(t[1]), 2)] if t is not None else None,
                        "pinned": name in pinned,
                        "residual": round(float(r), 2) if r is not None and math.isfinite(r) else None,
                        "confidence": round(float(confidence[name]), 2) if name in confidence else None})
        self._names = names
        self.handles = {"seq": int(seq), "points": out}

    def set_bones(self, pairs: Iterable[tuple[int, int]]) -> None:
        """The stick figure's lines (:meth:`show_figure`): pairs of indices into the points
        of :meth:`show_points`, drawn in the second one's side colour."""
        out = [[int(a), int(b)] for a, b in pairs]
        if any(min(pair) < 0 for pair in out):
            raise HumocapError(f"bones: expected pairs of point indices ≥ 0, got {out}")
        if out != self.bones:
            self.bones = out

    def show_figure(self, uv, seq: int) -> None:
        """Draw the handles at ``uv`` (``(P, 2)`` image pixels in the order of the points
        shown; NaN: not drawn) joined by the :attr:`bones`, at once, over the image shown:
        a drag move's fitted pose before the image of it is ready.  ``seq``: the drag
        message it answers; once an image answering it (or a later one) comes with
        :meth:`show_points`, the figure goes and the handles are the image's again.
        One small message (no image, no trait)."""
        if not self._names:              # no handles on screen yet: nothing to move
            return
        arr = np.asarray(uv, dtype=float)
        if arr.shape != (len(self._names), 2):
            raise HumocapError(f"uv: expected shape ({len(self._names)}, 2) (one pixel position per point "
                               f"shown), got {arr.shape}")
        ok = np.isfinite(arr).all(axis=1)
        rounded = np.round(np.where(ok[:, None], arr, 0.0), 2).tolist()
        self.send({"type": "figure", "seq": int(seq),
                   "uv": [pair if good else None for pair, good in zip(rounded, ok.tolist())]})

    def show_depth(self, xz, parents, *, preview=None, label: str = "", sides: Iterable[str] | None = None) -> None:
        """The top view: joints at camera ``(x, z)`` metres (x right, z depth) joined to
        their ``parents`` (-1: none); ``preview`` another pose's, drawn dashed."""
        pts = np.asarray(xz, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(parents) != len(pts):
            raise HumocapError(f"xz: expected shape ({len(parents)}, 2), got {pts.shape}")

        def rows(a):
            return [[round(float(x), 4), round(float(z), 4)] if np.isfinite(x) and np.isfinite(z) else None
                    for x, z in a]

        prev = None if preview is None else np.asarray(preview, dtype=float)
        if prev is not None and prev.shape != pts.shape:
            raise HumocapError(f"preview: expected shape {pts.shape}, got {prev.shape}")
        self.depth = {"points": rows(pts), "parents": [int(p) for p in parents],
                      "sides": list(sides) if sides is not None else ["centre"] * len(pts),
                      "preview": rows(prev) if prev is not None else None, "label": str(label)}

    def close_view(self, notice: str = "closed: run the cell again") -> None:
        """Grey out, show ``notice`` over the image, ignore input from now on."""
        self.notice = notice
        self.enabled = False

    # ------------------------------------------------------------------ browser → kernel
    def on_drag(self, callback: Callable[[str, float, float, bool], object]) -> None:
        """``callback(point, u, v, final)`` for each handle move (image pixels); ``final``
        on release.  Moves are coalesced: the latest position while one is handled."""
        self._callbacks["drag"].append(callback)

    def on_click(self, callback: Callable[[float, float], object]) -> None:
        """``callback(u, v)`` for a click on the image away from the handles."""
        self._callbacks["click"].append(callback)

    def on_action(self, callback: Callable[[str, str], object]) -> None:
        """``callback(action, point)``: one of :data:`ACTIONS` on a point (``""`` for none)."""
        self._callbacks["action"].append(callback)

    def on_key(self, callback: Callable[[str], object]) -> None:
        """``callback(command)``: one of :data:`COMMANDS`, from a keyboard shortcut."""
        self._callbacks["key"].append(callback)

    def handle_message(self, content: object) -> None:
        """Check one message from the browser and run its callbacks (an ill-formed message
        is logged and dropped: it comes from the page, not from the user).  A closed
        canvas ignores every message."""
        try:
            kind, args, seq = self._parse(content)
        except HumocapError as exc:
            log.warning("FrameCanvas: ignored a message from the browser: %s", exc)
            return
        if seq is not None:
            self.drag_seq = seq
        try:
            if self.enabled:
                for callback in list(self._callbacks[kind]):
                    callback(*args)
        finally:
            if seq is not None:
                self.send({"type": "ack", "seq": seq})

    def _parse(self, content: object) -> tuple[str, tuple, int | None]:
        if not isinstance(content, dict):
            raise HumocapError(f"expected a dict, got {type(content).__name__}")
        kind = content.get("type")
        if kind == "drag":
            point = self._point(content.get("point"), "drag.point")
            u, v = _finite(content.get("u"), "drag.u"), _finite(content.get("v"), "drag.v")
            seq = content.get("seq")
            if isinstance(seq, bool) or not isinstance(seq, int):
                raise HumocapError(f"drag.seq: expected an integer, got {seq!r}")
            return "drag", (point, u, v, bool(content.get("final"))), seq
        if kind == "click":
            return "click", (_finite(content.get("u"), "click.u"), _finite(content.get("v"), "click.v")), None
        if kind == "action":
            action = content.get("action")
            if action not in ACTIONS:
                raise HumocapError(f"action: expected one of {ACTIONS}, got {action!r}")
            point = content.get("point") or ""
            if point:
                point = self._point(point, "action.point")
            return "action", (action, point), None
        if kind == "key":
            command = content.get("command")
            if command not in COMMANDS:
                raise HumocapError(f"key.command: expected one of {COMMANDS}, got {command!r}")
            return "key", (command,), None
        raise HumocapError(f"type: expected 'drag', 'click', 'action' or 'key', got {kind!r}")

    def _point(self, name: object, what: str) -> str:
        if not isinstance(name, str) or name not in self._names:
            raise HumocapError(f"{what}: expected one of the points shown, got {name!r}")
        return name
