// fascdf run --monitor: polls GET api/live about 20 times a second (the next request 50 ms
// after the previous reply) and redraws the rolling window; stops when the run has ended.
"use strict";
(() => {
  const PERIOD_MS = 50;
  const FINAL = new Set(["completed", "diverged", "failed", "interrupted"]);
  const body = document.body;
  let updates = 0;

  function text(id, value) {
    document.getElementById(id).textContent = value;
  }

  async function show(live) {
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
    const container = document.getElementById("figures");
    const started = performance.now();
    await Promise.all(live.figures.map((figure) =>
      FascdfPlots.draw(FascdfPlots.figureElement(container, figure.file), figure, null)));
    body.dataset.updates = String(++updates);
    body.dataset.drawMs = (performance.now() - started).toFixed(1);
  }

  async function poll() {
    let live;
    try {
      const response = await fetch("api/live", {cache: "no-store"});
      live = await response.json();
    } catch (error) {
      text("status", `${body.dataset.status}; the run's process has ended (no more updates)`);
      body.dataset.state = "idle";
      return;
    }
    await show(live);
    if (FINAL.has(live.status)) {
      body.dataset.state = "idle";
      return;
    }
    setTimeout(poll, PERIOD_MS);
  }

  poll();
})();
