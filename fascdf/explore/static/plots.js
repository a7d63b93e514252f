// The scenario's figures drawn with plotly.js: a full-run panel and, where the figure
// declares `zoom`, a panel of the last seconds. Curves arrive as base64 float32 (decoded
// into typed arrays, which plotly.js draws directly). A pinned run is drawn faded underneath.
"use strict";
const FascdfPlots = (() => {
  const COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"];
  const PINNED = "#9a9a9a";

  function decode(text) {
    const binary = atob(text);
    const bytes = new Uint8Array(binary.length);
    for (let i = 0; i < binary.length; i++) bytes[i] = binary.charCodeAt(i);
    return new Float32Array(bytes.buffer);
  }

  function curveTraces(figure, pinned) {
    const out = [];
    figure.curves.forEach((curve, j) => {
      const line = {color: pinned ? PINNED : COLORS[curve.color % COLORS.length], dash: curve.dash, width: pinned ? 1 : 1.3};
      const name = pinned ? `${curve.label} (pinned)` : curve.label;
      out.push({type: "scatter", mode: "lines", name, legendgroup: name, line, opacity: pinned ? 0.55 : 1,
                x: decode(curve.full.x), y: decode(curve.full.y), hoverlabel: {namelength: -1}});
      if (curve.zoom && figure.zoom) {
        out.push({type: "scatter", mode: "lines", name, legendgroup: name, showlegend: false, line,
                  opacity: pinned ? 0.55 : 1, xaxis: "x2", yaxis: "y2",
                  x: decode(curve.zoom.x), y: decode(curve.zoom.y)});
      }
    });
    return out;
  }

  function layout(figure) {
    const zoomed = Boolean(figure.zoom);
    const result = {
      title: {text: figure.title, font: {size: 13}}, height: 280, margin: {l: 60, r: 12, t: 34, b: 64},
      xaxis: {domain: zoomed ? [0, 0.64] : [0, 1], title: {text: "time t [s]"}},
      yaxis: {title: {text: figure.ylabel}}, legend: {orientation: "h", x: 0, y: -0.3, yanchor: "top"}, uirevision: "keep",
      showlegend: true,
    };
    if (zoomed) {
      result.xaxis2 = {domain: [0.72, 1], anchor: "y2", title: {text: `last ${figure.zoom} s`}};
      result.yaxis2 = {anchor: "x2", exponentformat: "e"};
    }
    return result;
  }

  // Draw `figure` (and the pinned run's figure of the same file, if any) into `element`.
  function draw(element, figure, pinnedFigure) {
    const traces = pinnedFigure ? curveTraces(pinnedFigure, true) : [];
    traces.push(...curveTraces(figure, false));
    return Plotly.react(element, traces, layout(figure), {displaylogo: false, responsive: true});
  }

  // The <div> of each figure, made once, in `container`.
  function figureElement(container, file) {
    const id = `figure-${file.replace(/[^A-Za-z0-9_-]/g, "_")}`;
    let element = document.getElementById(id);
    if (!element) {
      element = document.createElement("div");
      element.id = id;
      element.className = "figure";
      element.dataset.figure = file;
      container.appendChild(element);
    }
    return element;
  }

  return {decode, draw, figureElement};
})();
