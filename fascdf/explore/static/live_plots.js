// The monitor's rolling window drawn on a plain <canvas> (plotly.js, which the explorer uses,
// takes 100-200 ms to redraw six figures in headless Chromium: too slow for about 20 updates
// a second). Each figure keeps its curves in element.data ([{x, y}] as Float32Array, as the
// explorer's plotly traces hold them); a redraw is a few polylines, axes and tick labels.
"use strict";
const FascdfLive = (() => {
  const COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"];
  const DASHES = {solid: [], dash: [6, 4], dot: [2, 3], dashdot: [6, 3, 2, 3]};
  const HEIGHT = 240;
  const MARGIN = {left: 64, right: 12, top: 8, bottom: 34};

  // Set up `element` for `figure` (title, legend, canvas) with empty curves.
  function reset(element, figure) {
    element.replaceChildren();
    const title = document.createElement("div");
    title.className = "live-title";
    title.innerHTML = figure.title;            // label_html: the server's escaped labels
    const canvas = document.createElement("canvas");
    canvas.className = "live-canvas";
    const legend = document.createElement("div");
    legend.className = "live-legend";
    figure.curves.forEach((curve) => {
      const item = document.createElement("span");
      item.style.color = COLORS[curve.color % COLORS.length];
      item.innerHTML = `&#9644; ${curve.label}`;
      legend.appendChild(item);
    });
    element.append(title, canvas, legend);
    element.live = {figure, canvas};
    element.data = figure.curves.map(() => ({x: new Float32Array(0), y: new Float32Array(0)}));
    paint(element);
  }

  function kept(old, added, maxPoints) {
    const length = Math.min(maxPoints, old.length + added.length);
    const out = new Float32Array(length);
    const fromOld = length - added.length;
    if (fromOld > 0) out.set(old.subarray(old.length - fromOld), 0);
    out.set(fromOld >= 0 ? added : added.subarray(-length), Math.max(0, fromOld));
    return out;
  }

  // Append points to each curve, keeping the last `maxPoints`, and redraw.
  function extend(element, xs, ys, maxPoints) {
    element.data = element.data.map((trace, j) => ({x: kept(trace.x, xs[j], maxPoints),
                                                    y: kept(trace.y, ys[j], maxPoints)}));
    paint(element);
  }

  function range(arrays) {
    let low = Infinity, high = -Infinity;
    for (const values of arrays) {
      for (let i = 0; i < values.length; i++) {
        const v = values[i];
        if (v < low) low = v;
        if (v > high) high = v;
      }
    }
    if (!(low <= high)) return [0, 1];
    if (low === high) return [low - 0.5, high + 0.5];
    const pad = 0.05 * (high - low);
    return [low - pad, high + pad];
  }

  function ticks([low, high], count) {
    const raw = (high - low) / count;
    const power = 10 ** Math.floor(Math.log10(raw));
    const step = [1, 2, 5, 10].map((m) => m * power).find((s) => s >= raw);
    const out = [];
    for (let t = Math.ceil(low / step) * step; t <= high; t += step) out.push(Math.abs(t) < step * 1e-9 ? 0 : t);
    return out;
  }

  function label(value) {
    const magnitude = Math.abs(value);
    return magnitude !== 0 && (magnitude < 1e-3 || magnitude >= 1e4) ? value.toExponential(1) : String(+value.toPrecision(4));
  }

  function paint(element) {
    const {figure, canvas} = element.live;
    const ratio = window.devicePixelRatio || 1;
    const width = Math.max(200, element.clientWidth || 600);
    if (canvas.width !== Math.round(width * ratio)) {
      canvas.width = Math.round(width * ratio);
      canvas.height = Math.round(HEIGHT * ratio);
      canvas.style.width = `${width}px`;
      canvas.style.height = `${HEIGHT}px`;
    }
    const g = canvas.getContext("2d");
    g.setTransform(ratio, 0, 0, ratio, 0, 0);
    g.clearRect(0, 0, width, HEIGHT);
    const plotWidth = width - MARGIN.left - MARGIN.right, plotHeight = HEIGHT - MARGIN.top - MARGIN.bottom;
    const xr = range(element.data.map((trace) => trace.x)), yr = range(element.data.map((trace) => trace.y));
    const px = (x) => MARGIN.left + (x - xr[0]) / (xr[1] - xr[0]) * plotWidth;
    const py = (y) => MARGIN.top + (1 - (y - yr[0]) / (yr[1] - yr[0])) * plotHeight;
    g.font = "11px sans-serif";
    g.strokeStyle = "#e5e5e5";
    g.fillStyle = "#444";
    g.lineWidth = 1;
    g.setLineDash([]);
    g.textAlign = "right";
    g.textBaseline = "middle";
    for (const t of ticks(yr, 5)) {
      g.beginPath(); g.moveTo(MARGIN.left, py(t)); g.lineTo(MARGIN.left + plotWidth, py(t)); g.stroke();
      g.fillText(label(t), MARGIN.left - 6, py(t));
    }
    g.textAlign = "center";
    g.textBaseline = "top";
    for (const t of ticks(xr, 8)) {
      g.beginPath(); g.moveTo(px(t), MARGIN.top); g.lineTo(px(t), MARGIN.top + plotHeight); g.stroke();
      g.fillText(label(t), px(t), MARGIN.top + plotHeight + 4);
    }
    g.fillText("time t [s]", MARGIN.left + plotWidth / 2, MARGIN.top + plotHeight + 18);
    g.strokeStyle = "#888";
    g.strokeRect(MARGIN.left, MARGIN.top, plotWidth, plotHeight);
    element.data.forEach((trace, j) => {
      const curve = figure.curves[j];
      g.strokeStyle = COLORS[curve.color % COLORS.length];
      g.lineWidth = 1.3;
      g.setLineDash(DASHES[curve.dash] || []);
      g.beginPath();
      for (let i = 0; i < trace.x.length; i++) {
        if (i === 0) g.moveTo(px(trace.x[i]), py(trace.y[i]));
        else g.lineTo(px(trace.x[i]), py(trace.y[i]));
      }
      g.stroke();
    });
  }

  return {reset, extend};
})();
