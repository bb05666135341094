// The explorers' live view, drawn in the page (camcourse/widgets/_page.py).
//
// The kernel sends the figure's fixed part once, as a PNG ("background"),
// and on every update only what moves ("frame"): paths in canvas pixels
// (a Float32Array of x, y pairs and a Uint8Array of matplotlib path codes),
// their paint, and opaque images as their data pixels with the screen row
// and column each screen pixel takes them from. A frame is drawn at once, in
// the task that receives it: the background, then the operations in order.

const MOVETO = 1, LINETO = 2, CURVE3 = 3, CURVE4 = 4, CLOSEPOLY = 79;

function view(b, Kind) {
  return new Kind(b.buffer, b.byteOffset, b.byteLength / Kind.BYTES_PER_ELEMENT);
}

function path2d(xy, codes, start, count, dx = 0, dy = 0) {
  const p = new Path2D();
  const end = start + count;
  for (let i = start; i < end; ) {
    const c = codes[i], x = xy[2 * i] + dx, y = xy[2 * i + 1] + dy;
    if (c === MOVETO) { p.moveTo(x, y); i += 1; }
    else if (c === LINETO) { p.lineTo(x, y); i += 1; }
    else if (c === CURVE3) { p.quadraticCurveTo(x, y, xy[2 * i + 2] + dx, xy[2 * i + 3] + dy); i += 2; }
    else if (c === CURVE4) {
      p.bezierCurveTo(x, y, xy[2 * i + 2] + dx, xy[2 * i + 3] + dy, xy[2 * i + 4] + dx, xy[2 * i + 5] + dy);
      i += 3;
    } else if (c === CLOSEPOLY) { p.closePath(); i += 1; }
    else { i += 1; }
  }
  return p;
}

const rgba = (c) => `rgba(${Math.round(c[0] * 255)},${Math.round(c[1] * 255)},${Math.round(c[2] * 255)},${c[3]})`;
const CAPS = { butt: "butt", round: "round", projecting: "square" };

function paint(ctx, op, shape) {
  if (op.fill) { ctx.fillStyle = rgba(op.fill); ctx.fill(shape); }
  if (op.stroke) {
    ctx.strokeStyle = rgba(op.stroke);
    ctx.lineWidth = op.lw;
    ctx.lineCap = CAPS[op.cap] || "butt";
    ctx.lineJoin = op.join || "miter";
    ctx.setLineDash(op.dash ? op.dash[1] : []);
    ctx.lineDashOffset = op.dash ? op.dash[0] : 0;
    ctx.stroke(shape);
  }
}

function clip(ctx, op, xy, codes) {
  if (op.clip) { const r = new Path2D(); r.rect(...op.clip); ctx.clip(r); }
  if (op.clip_path) ctx.clip(path2d(xy, codes, op.clip_path[0], op.clip_path[1]));
}

function image(ctx, op, buffers) {
  const data = view(buffers[op.data], Uint32Array);
  const rows = view(buffers[op.rows], Int32Array), cols = view(buffers[op.cols], Int32Array);
  const w = cols.length, h = rows.length;
  const out = new ImageData(w, h);
  const px = new Uint32Array(out.data.buffer);
  for (let y = 0; y < h; y++) {
    const src = rows[y] * op.width, dst = y * w;
    for (let x = 0; x < w; x++) px[dst + x] = data[src + cols[x]];
  }
  ctx.putImageData(out, op.at[0], op.at[1]);
}

function draw(ctx, background, frame) {
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  if (background) ctx.drawImage(background, 0, 0);
  else ctx.clearRect(0, 0, ctx.canvas.width, ctx.canvas.height);
  if (!frame || !frame.ops) return;
  const buffers = frame.buffers || [];
  const xy = buffers.length ? view(buffers[0], Float32Array) : new Float32Array(0);
  const codes = buffers.length ? view(buffers[1], Uint8Array) : new Uint8Array(0);
  for (const op of frame.ops) {
    if (op.kind === "image") { image(ctx, op, buffers); continue; }
    ctx.save();
    clip(ctx, op, xy, codes);
    if (op.kind === "path") {
      paint(ctx, op, path2d(xy, codes, op.path[0], op.path[1]));
    } else if (op.kind === "markers") {
      const marker = path2d(xy, codes, op.path[0], op.path[1]);
      const [start, count] = op.at;
      for (let i = start; i < start + count; i++) {
        ctx.setTransform(1, 0, 0, 1, xy[2 * i], xy[2 * i + 1]);
        paint(ctx, op, marker);
      }
    }
    ctx.restore();
  }
}

function render({ model, el }) {
  const canvas = document.createElement("canvas");
  canvas.className = "camcourse-live-canvas";
  canvas.style.flex = "none";
  const readout = document.createElement("div");
  readout.className = "camcourse-live-readout";
  readout.style.margin = "2px 8px";
  el.classList.add("camcourse-live");
  el.style.display = "flex";
  el.style.alignItems = "flex-start";
  el.style.flexDirection = model.get("readout_beside") ? "row" : "column";
  if (model.get("readout_beside")) el.append(canvas, readout);
  else el.append(readout, canvas);
  let shown = null;
  const ctx = canvas.getContext("2d");
  let background = null;
  let pending = Promise.resolve();
  const redraw = () => {
    const frame = model.get("frame");
    if (canvas.width !== frame.width || canvas.height !== frame.height) {
      canvas.width = frame.width || 1;
      canvas.height = frame.height || 1;
    }
    draw(ctx, background, frame);
    const html = model.get("readout");
    if (html !== shown) { readout.innerHTML = html; shown = html; }
  };
  const load = () => {
    const png = model.get("background");
    if (!png || !png.byteLength) { background = null; return Promise.resolve(); }
    return createImageBitmap(new Blob([png], { type: "image/png" })).then((bitmap) => {
      if (background && background.close) background.close();
      background = bitmap;
    }, () => { background = null; });
  };
  // Both may change in one message: a new background is decoded before the
  // frame that goes with it is drawn; a frame alone is drawn in the task
  // that brought it (a microtask after the message's handlers).
  let backgroundChanged = false, queued = false;
  const flush = () => {
    queued = false;
    if (backgroundChanged) { backgroundChanged = false; pending = pending.then(load); }
    pending = pending.then(redraw);
  };
  const schedule = () => { if (!queued) { queued = true; queueMicrotask(flush); } };
  const onBackground = () => { backgroundChanged = true; schedule(); };
  model.on("change:background", onBackground);
  model.on("change:frame", schedule);
  model.on("change:readout", schedule);
  pending = load().then(redraw);
  return () => {
    model.off("change:background", onBackground);
    model.off("change:frame", schedule);
    model.off("change:readout", schedule);
    if (background && background.close) background.close();
  };
}

export default { render };
