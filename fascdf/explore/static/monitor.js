// fascdf run --monitor: asks GET api/live/NEXT about 20 times a second (NEXT: the first row
// not yet received) for the rows recorded since; the server sends them as min/max bins and
// this page keeps the rolling window (the last window_points points of each curve).
// Asking and drawing are decoupled: replies queue up, and one animation frame draws all that
// have arrived on canvases (live_plots.js); stops when the run has ended.
"use strict";
(() => {
  const PERIOD_MS = 50;
  const FINAL = new Set(["completed", "diverged", "failed", "interrupted"]);
  const body = document.body;
  const queue = [];     // replies not drawn yet
  let next = 0;         // the first row the page does not have
  let drawing = false;
  let ended = false;
  let updates = 0;
  let replyMsTotal = 0;
  let drawMsTotal = 0;

  function text(id, value) {
    document.getElementById(id).textContent = value;
  }

  function showStatus(live) {
    text("scenario", live.scenario);
    document.title = `fascdf monitor: ${live.scenario}`;
    body.dataset.status = live.status;
    text("status", live.status);
    const time = document.getElementById("time");
    time.dataset.time = String(live.time);
    time.textContent = `${live.time.toFixed(3)} s of ${live.start_time} .. ${live.stop_time} s`;
    text("steps", `${live.steps_done} of ${live.steps} (${(100 * live.steps_done / live.steps).toFixed(1)} %)`);
    text("rate", live.rate_hz ? `${live.rate_hz.toFixed(0)} steps/s, ${live.elapsed_s.toFixed(1)} s since start` : "");
    if (live.realtime) {
      const share = live.realtime.on_time_fraction;
      text("pacing", `x${live.realtime.factor}: ${share === null ? "n/a" : (100 * share).toFixed(2)} % of the ` +
        `steps on time, ${live.realtime.overruns} overruns`);
    }
    text("run-message", live.error ? `error: ${live.error}` : "");
  }

  function concat(chunks) {
    const out = new Float32Array(chunks.reduce((n, chunk) => n + chunk.length, 0));
    let at = 0;
    for (const chunk of chunks) {
      out.set(chunk, at);
      at += chunk.length;
    }
    return out;
  }

  // Draw the queued replies: from the last one that resets the window (drawn anew, its
  // figures empty, then filled), the points of each curve appended in one go.
  async function draw() {
    const started = performance.now();
    const replies = queue.splice(0);
    const reset = replies.map((live) => live.reset).lastIndexOf(true);
    const drawn = reset >= 0 ? replies.slice(reset) : replies;
    const container = document.getElementById("figures");
    const windowPoints = drawn[drawn.length - 1].window_points;
    if (reset >= 0) {
      for (const figure of drawn[0].figures) FascdfLive.reset(FascdfPlots.figureElement(container, figure.file), figure);
    }
    const figures = drawn[0].figures.map((figure, i) => ({
      file: figure.file,
      xs: figure.curves.map((_, j) => concat(drawn.map((live) => FascdfPlots.decode(live.figures[i].curves[j].full.x)))),
      ys: figure.curves.map((_, j) => concat(drawn.map((live) => FascdfPlots.decode(live.figures[i].curves[j].full.y)))),
    }));
    for (const figure of figures.filter((each) => each.xs.some((x) => x.length))) {
      FascdfLive.extend(FascdfPlots.figureElement(container, figure.file), figure.xs, figure.ys, windowPoints);
    }
    const took = performance.now() - started;
    body.dataset.updates = String(++updates);
    body.dataset.drawMs = took.toFixed(1);
    drawMsTotal += took;
    body.dataset.drawMsTotal = drawMsTotal.toFixed(1);
  }

  // After drawing, rest as long as the drawing took before the next frame: the page's main
  // thread draws at most half the time, so a slow machine (where the paced loop needs the
  // cores) gets fewer updates, each with all the rows that arrived meanwhile.
  function frame() {
    drawing = true;
    const started = performance.now();
    draw().finally(() => setTimeout(() => {
      drawing = false;
      if (queue.length) {
        drawing = true;
        requestAnimationFrame(frame);
      } else if (ended) {
        body.dataset.state = "idle";
      }
    }, performance.now() - started));
  }

  async function poll() {
    const asked = performance.now();
    let live;
    try {
      const response = await fetch(`api/live/${next}`, {cache: "no-store"});
      live = await response.json();
    } catch (error) {
      text("status", `${body.dataset.status}; the run's process has ended (no more updates)`);
      ended = true;
      if (!drawing) body.dataset.state = "idle";
      return;
    }
    replyMsTotal += performance.now() - asked;
    body.dataset.replies = String(Number(body.dataset.replies || 0) + 1);
    body.dataset.replyMsTotal = replyMsTotal.toFixed(1);
    next = live.next;
    showStatus(live);
    ended = FINAL.has(live.status);
    if (live.figures.length && (live.reset || next > 0)) {
      queue.push(live);
      if (!drawing) {
        drawing = true;
        requestAnimationFrame(frame);
      }
    } else if (ended && !drawing) {
      body.dataset.state = "idle";
    }
    if (!ended) setTimeout(poll, Math.max(0, PERIOD_MS - (performance.now() - asked)));
  }

  poll();
})();
