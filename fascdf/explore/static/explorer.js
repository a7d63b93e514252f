// fascdf explore: the controls (built from GET api/scenario), a debounced re-run on every
// change (POST api/run; a newer change supersedes the run in progress), the indexes,
// the [expect] checks and the figures; pin, save. Everything shown is set as text
// (textContent), never as markup; plotly.js gets the labels the server made.
"use strict";
(() => {
  const DEBOUNCE_MS = 150;
  const body = document.body;
  const form = document.getElementById("parameters");
  const elements = new Map();   // control name -> its form element
  let controls = [];
  let latest = null;            // the last good run's reply (with its figures)
  let pinned = null;
  let timer = null;
  let sequence = 0;             // requests sent; only the newest one's reply is shown
  let lastChanged = null;
  let changedAt = null;         // performance.now() of the change the shown run answers
  let busy = 0;

  function setState() {
    body.dataset.state = timer !== null || busy > 0 ? "running" : "idle";
  }

  async function api(method, route, documentToSend) {
    const options = {method, headers: {}};
    if (documentToSend !== undefined) {
      options.headers["Content-Type"] = "application/json";
      options.body = JSON.stringify(documentToSend);
    }
    const response = await fetch(`api/${route}`, options);
    const type = response.headers.get("Content-Type") || "";
    if (!type.startsWith("application/json")) {
      return {status: "failed", message: `error: ${response.status} ${(await response.text()).trim()}`};
    }
    return response.json();
  }

  function element(tag, properties, children) {
    const node = document.createElement(tag);
    Object.assign(node, properties || {});
    for (const child of children || []) node.append(child);
    return node;
  }

  function hint(control) {
    const range = control.minimum !== null || control.maximum !== null
      ? ` in [${control.minimum ?? "-inf"}, ${control.maximum ?? "inf"}]` : "";
    return `${control.unit ? control.unit : ""}${range}`.trim();
  }

  function buildControl(control) {
    const id = `control-${control.name}`;
    let input;
    if (control.choices) {
      input = element("select", {id, name: control.name});
      for (const choice of control.choices) input.append(element("option", {value: choice, textContent: choice}));
      input.value = control.value;
      input.addEventListener("change", () => changed(control.name));
    } else {
      input = element("input", {id, name: control.name, value: control.value, spellcheck: false,
                                inputMode: control.kind === "number" || control.kind === "integer" ? "decimal" : "text"});
      input.addEventListener("input", () => changed(control.name));
    }
    input.title = control.description;
    elements.set(control.name, input);
    const label = element("label", {htmlFor: id, textContent: control.variable});
    const message = element("span", {className: "message"});
    message.dataset.for = control.name;
    message.setAttribute("role", "alert");
    const row = element("div", {className: "control"}, [label, input, element("span", {className: "hint",
      textContent: hint(control)}), message]);
    row.dataset.default = control.default;
    return row;
  }

  function buildControls(list) {
    const byComponent = new Map();
    for (const control of list) {
      if (!byComponent.has(control.component)) byComponent.set(control.component, []);
      byComponent.get(control.component).push(control);
    }
    for (const [component, items] of byComponent) {
      const fieldset = element("fieldset", {}, [element("legend", {textContent: component})]);
      const groups = new Map();
      for (const control of items) {
        if (control.group === null) {
          fieldset.append(buildControl(control));
          continue;
        }
        if (!groups.has(control.group)) {
          const details = element("details", {}, [element("summary", {textContent: `${control.group}[...]`})]);
          groups.set(control.group, details);
          fieldset.append(details);
        }
        groups.get(control.group).append(buildControl(control));
      }
      form.append(fieldset);
    }
    form.addEventListener("submit", (event) => event.preventDefault());
  }

  // The controls whose text differs from the scenario's value: what `--set` would give.
  function currentSet() {
    const set = {};
    for (const control of controls) {
      const value = elements.get(control.name).value.trim();
      if (value !== control.default) set[control.name] = value;
    }
    return set;
  }

  function changed(name) {
    lastChanged = name;
    changedAt = performance.now();
    if (timer !== null) clearTimeout(timer);
    timer = setTimeout(() => { timer = null; run(); }, DEBOUNCE_MS);
    setState();
  }

  function clearMessages() {
    for (const node of document.querySelectorAll(".control .message")) node.textContent = "";
    for (const input of elements.values()) input.removeAttribute("aria-invalid");
    document.getElementById("run-message").textContent = "";
  }

  async function run() {
    const mine = ++sequence;
    const since = changedAt;
    busy += 1;
    setState();
    try {
      const sent = performance.now();
      const reply = await api("POST", "run", {set: currentSet(), plots: true});
      const received = performance.now();
      if (mine === sequence) {
        await show(reply);
        if (since !== null && reply.status === "completed") {   // what benchmarks/explore_speed.py reads
          const drawn = performance.now();
          Object.assign(body.dataset, {changeToPlotMs: (drawn - since).toFixed(1), replyMs: (received - sent).toFixed(1),
                                       drawMs: (drawn - received).toFixed(1)});
        }
      }
    } catch (error) {
      if (mine === sequence) show({status: "failed", message: `error: the server did not answer (${error})`});
    } finally {
      busy -= 1;
      setState();
    }
  }

  async function show(reply) {
    const status = document.getElementById("status");
    if (reply.status === "superseded") {
      status.textContent = "superseded by a newer request";
      return;
    }
    clearMessages();
    if (reply.status === "completed") {
      latest = reply;
      body.dataset.run = String(reply.run);
      status.textContent = `run ${reply.run}: completed, ${reply.steps} steps in ${reply.wall_time_s.toFixed(2)} s ` +
        `(${reply.loop} loop)`;
      await render();
      return;
    }
    const name = reply.field && elements.has(reply.field) ? reply.field : lastChanged;
    const beside = name ? document.querySelector(`.message[data-for="${CSS.escape(name)}"]`) : null;
    if (beside) {
      beside.textContent = reply.message;
      elements.get(name).setAttribute("aria-invalid", "true");
    }
    document.getElementById("run-message").textContent = reply.message;
    status.textContent = latest ? `${reply.status}; showing the last good run (${latest.run})` : reply.status;
  }

  function percent(value, reference) {
    if (typeof value !== "number" || typeof reference !== "number" || reference === 0) return "n/a";
    const change = (value - reference) / reference * 100;
    return `${change >= 0 ? "+" : ""}${change.toFixed(2)}%`;
  }

  function renderIndexes() {
    const rows = document.querySelector("#indexes tbody");
    rows.replaceChildren();
    for (const [name, index] of Object.entries(latest.indexes)) {
      const value = element("td", {textContent: index.text});
      value.dataset.index = name;
      const reference = pinned ? pinned.indexes[name] : null;
      const before = element("td", {textContent: reference ? reference.text : ""});
      before.dataset.pinned = name;
      const change = element("td", {textContent: reference ? percent(index.value, reference.value) : ""});
      change.dataset.change = name;
      rows.append(element("tr", {}, [element("th", {scope: "row", textContent: name}), value, before, change]));
    }
  }

  function renderExpectations() {
    const list = document.getElementById("expectations");
    list.replaceChildren();
    for (const outcome of latest.expectations) {
      const verdict = element("span", {className: outcome.passed ? "pass" : "fail",
                                       textContent: outcome.passed ? "PASS" : "FAIL"});
      const item = element("li", {}, [verdict, ` ${outcome.check}: got ${outcome.actual}`]);
      item.dataset.expect = outcome.check;
      item.dataset.passed = String(outcome.passed);
      list.append(item);
    }
  }

  function renderFigures() {
    const container = document.getElementById("figures");
    const pinnedByFile = new Map((pinned ? pinned.figures : []).map((f) => [f.file, f]));
    return Promise.all(latest.figures.map((figure) =>
      FascdfPlots.draw(FascdfPlots.figureElement(container, figure.file), figure, pinnedByFile.get(figure.file))));
  }

  function render() {
    renderIndexes();
    renderExpectations();
    document.getElementById("unpin").disabled = pinned === null;
    return renderFigures();
  }

  async function save() {
    const result = document.getElementById("save-result");
    const name = document.getElementById("save-name").value.trim();
    result.textContent = "saving";
    result.dataset.state = "saving";
    busy += 1;
    setState();
    try {
      const reply = await api("POST", "save", {name});
      if (reply.scenario_file) {
        result.textContent = `saved run ${reply.run}: ${reply.scenario_file} and ${reply.results}`;
        result.dataset.state = "saved";
        result.dataset.scenarioFile = reply.scenario_file;
        result.dataset.results = reply.results;
      } else {
        result.textContent = reply.message;
        result.dataset.state = "refused";
      }
    } finally {
      busy -= 1;
      setState();
    }
  }

  async function start() {
    const scenario = await api("GET", "scenario");
    if (!scenario.controls) {
      document.getElementById("status").textContent = scenario.message || "the server refused";
      return;
    }
    document.getElementById("scenario").textContent = scenario.scenario;
    document.getElementById("description").textContent = scenario.description;
    document.getElementById("save-name").value = `${scenario.scenario}_tuned`;
    document.title = `fascdf explore: ${scenario.scenario}`;
    controls = scenario.controls;
    buildControls(controls);
    document.getElementById("pin").addEventListener("click", () => { if (latest) { pinned = latest; render(); } });
    document.getElementById("unpin").addEventListener("click", () => { pinned = null; if (latest) render(); });
    document.getElementById("save").addEventListener("click", save);
    await run();
  }

  start();
})();
