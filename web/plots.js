// MagOps plots in the browser: uPlot (vendored in web/vendor/uplot, served by MagOps) over a
// run's series (GET /api/v1/runs/{id}/series) and a pass's telemetry (GET
// /api/v1/passes/{id}/telemetry). The page hands the data in; nothing is fetched here.
//
// Every chart of a page shares one time cursor (uPlot's cursor.sync): hovering one shows the
// values at that instant in every legend; a drag zooms all of them, a double-click resets all.
// The time axis is UTC, or seconds from the pass start on request. Charts follow their
// container's width (ResizeObserver) with text sized from the page's root font.
import uPlot from "/vendor/uplot/uPlot.esm.js";
import { html, setHtml } from "/html.js";

// One colour per axis (x, y, z, and q4 for quaternions), readable on the dark theme.
const AXIS = ["#4fc3f7", "#ffb74d", "#81c784", "#ba68c8"];
const GREY = "#cfd8dc",
  RED = "#e57373",
  FG = "#e0e6ea",
  GRID = "#29313a";
const NAMES = ["x", "y", "z"];
const DASH = [8, 5],
  DOT = [2, 4];
const SYNC_KEY = "magops-time";

// What is on the page: the charts, the time-axis mode, the pass start. Exposed to the browser
// tests as window.__magopsPlots (read only: scales, legends).
const state = { charts: [], mode: "utc", t0: null };
window.__magopsPlots = state;

const secs = (iso) => Date.parse(iso) / 1000;
const pad = (n, w = 2) => String(n).padStart(w, "0");
const finite = (v) => typeof v === "number" && Number.isFinite(v);

function utcClock(t, withMs) {
  const d = new Date(Math.round(t * 1000));
  const hms = `${pad(d.getUTCHours())}:${pad(d.getUTCMinutes())}:${pad(d.getUTCSeconds())}`;
  return withMs ? `${hms}.${pad(d.getUTCMilliseconds(), 3)}` : hms;
}
const utcDate = (t) => new Date(Math.round(t * 1000)).toISOString().slice(0, 10);

// The time axis's tick labels: hh:mm (or hh:mm:ss, or with milliseconds) in UTC, or seconds.
function timeTicks(u, splits, axisIdx, space, incr) {
  if (state.mode !== "utc") return splits.map((v) => fmtNum(v, incr));
  if (incr >= 86400) return splits.map(utcDate);
  return splits.map((v) => (incr >= 60 ? utcClock(v).slice(0, 5) : utcClock(v, incr < 1)));
}

// A number with as many decimals as its step needs (at most 6).
function fmtNum(v, step) {
  if (!finite(v)) return "—";
  const d = step > 0 ? Math.min(6, Math.max(0, Math.ceil(-Math.log10(step)))) : 2;
  return v.toFixed(d);
}

// Decimals for a legend value of a series whose values span `range`.
const decimalsFor = (range) => (range >= 1000 ? 0 : range >= 10 ? 1 : range >= 1 ? 2 : range >= 0.01 ? 4 : 6);

function fontPx() {
  return Math.round(parseFloat(getComputedStyle(document.documentElement).fontSize) * 0.85);
}

function heightFor(width) {
  return Math.round(Math.min(420, Math.max(220, width * 0.45)));
}

// A y range over the 1st–99th percentile of what is visible, for the filter's bias: its first
// minutes (3σ of thousands of nT) would otherwise flatten the band for the rest of the pass.
function robustRange(u, dataMin, dataMax) {
  const x = u.data[0];
  const lo = u.scales.x.min ?? x[0],
    hi = u.scales.x.max ?? x[x.length - 1];
  const ys = [];
  for (let s = 1; s < u.data.length; s++) {
    const d = u.data[s];
    for (let i = 0; i < x.length; i++) if (x[i] >= lo && x[i] <= hi && finite(d[i])) ys.push(d[i]);
  }
  if (!ys.length) return [dataMin ?? 0, dataMax ?? 1];
  ys.sort((a, b) => a - b);
  const q = (p) => ys[Math.round((ys.length - 1) * p)];
  const a = q(0.01),
    b = q(0.99),
    m = Math.max((b - a) * 0.08, 1e-9);
  return [a - m, b + m];
}

// Drops charts whose element has left the page (the dashboard re-renders on navigation).
function prune() {
  state.charts = state.charts.filter((c) => {
    if (c.el.isConnected) return true;
    c.resize.disconnect();
    c.u.destroy();
    return false;
  });
}

// One chart: `spec` = {id, title, unit, x (unix seconds), lines: [{label, values, colour,
// dash?, width?}], bands?: [[upper index, lower index, fill]], robust?}.
function chart(box, spec) {
  const fig = document.createElement("figure");
  fig.className = "uplot-box";
  fig.id = `plot-${spec.id}`;
  fig.dataset.plot = spec.id;
  const cap = document.createElement("figcaption");
  cap.textContent = spec.title;
  fig.appendChild(cap);
  const holder = document.createElement("div");
  holder.className = "uplot-holder";
  fig.appendChild(holder);
  box.appendChild(fig);
  const entry = { id: spec.id, spec, el: fig, holder, u: null, resize: null };
  build(entry);
  let lastWidth = holder.clientWidth,
    pending = false;
  // Resized in the next frame: resizing inside the observer's callback changes the height it
  // observes, which the browser reports as a ResizeObserver loop.
  entry.resize = new ResizeObserver(() => {
    if (pending) return;
    pending = true;
    requestAnimationFrame(() => {
      pending = false;
      const w = holder.clientWidth;
      if (entry.u && w > 0 && Math.abs(w - lastWidth) >= 1) {
        lastWidth = w;
        entry.u.setSize({ width: w, height: heightFor(w) });
      }
    });
  });
  entry.resize.observe(holder);
  state.charts.push(entry);
  return entry;
}

function build(entry) {
  const { spec, holder } = entry;
  const utc = state.mode === "utc";
  const t0 = state.t0 ?? spec.x[0];
  const xs = utc ? spec.x : spec.x.map((v) => v - t0);
  const px = fontPx();
  const font = `${px}px system-ui, sans-serif`;
  const width = Math.max(holder.clientWidth, 200);
  const span = (vals) => {
    let a = Infinity,
      b = -Infinity;
    for (const v of vals)
      if (finite(v)) {
        a = Math.min(a, v);
        b = Math.max(b, v);
      }
    return b > a ? b - a : Math.abs(a) || 1;
  };
  const axis = {
    stroke: FG,
    font,
    labelFont: font,
    grid: { stroke: GRID, width: 1 },
    ticks: { stroke: GRID, width: 1 },
  };
  const opts = {
    width,
    height: heightFor(width),
    tzDate: (ts) => uPlot.tzDate(new Date(ts * 1e3), "Etc/UTC"),
    scales: { x: { time: utc }, y: spec.robust ? { range: robustRange } : {} },
    cursor: { sync: { key: SYNC_KEY }, drag: { x: true, y: false, setScale: true }, points: { size: 7 } },
    legend: { live: true },
    axes: [
      {
        ...axis,
        label: utc ? `UTC, ${utcDate(spec.x[0])}` : "s from pass start",
        labelSize: px + 8,
        size: px * 2 + 12,
        space: px * 7,
        values: timeTicks,
      },
      { ...axis, label: spec.unit, labelSize: px + 8, size: px * 4 + 14, space: px * 2.5 },
    ],
    series: [
      {
        label: utc ? "UTC" : "t",
        value: (u, v) => (v == null ? "—" : utc ? `${utcClock(v, true)}` : `${v.toFixed(1)} s`),
      },
      ...spec.lines.map((l) => {
        const d = decimalsFor(span(l.values));
        return {
          label: l.label,
          stroke: l.colour,
          width: l.width ?? 1.5,
          dash: l.dash,
          spanGaps: Boolean(l.spanGaps),
          points: { show: Boolean(l.spanGaps) },
          value: (u, v) => (v == null ? "—" : `${v.toFixed(d)}${spec.unit ? " " + spec.unit : ""}`),
        };
      }),
    ],
    bands: (spec.bands || []).map(([a, b, fill]) => ({ series: [a, b], fill })),
  };
  if (entry.u) entry.u.destroy();
  entry.u = new uPlot(opts, [xs, ...spec.lines.map((l) => l.values)], holder);
}

// The bar above a page's plots: time axis UTC or seconds, the whole pass, how to use them.
function toolbar(box) {
  if (document.getElementById("plot-bar")) return;
  const bar = document.createElement("div");
  bar.id = "plot-bar";
  bar.className = "row plot-bar";
  setHtml(
    bar,
    html`<span>Time axis</span><button type="button" id="t-utc">UTC</button
      ><button type="button" id="t-rel">s from pass start</button><button type="button" id="t-whole">Whole pass</button
      ><span class="dim">Hover for values · drag to zoom · double-click to reset</span>`,
  );
  box.before(bar);
  const press = () => {
    bar.querySelector("#t-utc").setAttribute("aria-pressed", String(state.mode === "utc"));
    bar.querySelector("#t-rel").setAttribute("aria-pressed", String(state.mode !== "utc"));
  };
  const setMode = (mode) => {
    if (state.mode === mode) return;
    prune();
    // Keep the window zoomed to: the same instants on the new axis.
    const w = state.charts[0] && state.charts[0].u.scales.x;
    const shift = mode === "utc" ? state.t0 : -state.t0;
    const win = w && finite(w.min) ? [w.min + shift, w.max + shift] : null;
    state.mode = mode;
    for (const c of state.charts) build(c);
    if (win) for (const c of state.charts) c.u.setScale("x", { min: win[0], max: win[1] });
    press();
  };
  bar.querySelector("#t-utc").onclick = () => setMode("utc");
  bar.querySelector("#t-rel").onclick = () => setMode("rel");
  bar.querySelector("#t-whole").onclick = () => {
    prune();
    for (const c of state.charts) {
      const x = c.u.data[0];
      c.u.setScale("x", { min: x[0], max: x[x.length - 1] });
    }
  };
  press();
}

// Each telemetry sample's values keyed by its time in milliseconds, to pair with the series.
function byTime(telemetry) {
  const m = new Map();
  for (const s of telemetry.samples) m.set(Math.round(Date.parse(s.time_utc)), s);
  return m;
}

const norm = (v) => (v && v.every(finite) ? Math.hypot(v[0], v[1], v[2]) : null);
const comp = (v, i) => (v && finite(v[i]) ? v[i] : null);

function start(box, startUtc) {
  prune();
  state.t0 = secs(startUtc);
  toolbar(box);
}

// The raw telemetry of a pass (with or without a run): |B|, B in body axes, the gyro.
export function pass(box, { telemetry, startUtc }) {
  start(box, startUtc);
  box.replaceChildren();
  const s = telemetry.samples;
  if (!s.length) {
    setHtml(box, html`<p class="dim">No samples in this pass.</p>`);
    return;
  }
  const x = s.map((q) => secs(q.time_utc));
  chart(box, {
    id: "raw_field_magnitude",
    title: "Field magnitude |B| (as measured)",
    unit: "nT",
    x,
    lines: [{ label: "|B|", values: s.map((q) => norm(q.mag_nT)), colour: RED }],
  });
  chart(box, {
    id: "raw_field_components",
    title: "Field in body axes (as measured)",
    unit: "nT",
    x,
    lines: NAMES.map((n, i) => ({ label: `B${n}`, values: s.map((q) => comp(q.mag_nT, i)), colour: AXIS[i] })),
  });
  if (s.some((q) => q.gyro_dps && q.gyro_dps.some(finite))) {
    chart(box, {
      id: "raw_gyro",
      title: "Gyro (as measured)",
      unit: "deg/s",
      x,
      lines: NAMES.map((n, i) => ({ label: `ω${n}`, values: s.map((q) => comp(q.gyro_dps, i)), colour: AXIS[i] })),
    });
  }
}

// A succeeded run's plots: the field measured vs its model, the attitude, the angular velocity
// vs the gyro, the filter's bias with ±3σ (one chart and scale per axis), the attitude σ.
// A calibration-only run has the field magnitude only.
export function run(box, { series, telemetry, result, startUtc }) {
  start(box, startUtc);
  box.replaceChildren();
  const x = series.time_utc.map(secs);
  if (!x.length) {
    setHtml(box, html`<p class="dim">This run has no series.</p>`);
    return;
  }
  const tel = byTime(telemetry);
  const at = series.time_utc.map((t) => tel.get(Math.round(Date.parse(t))));
  const mag = (j) => (at[j] ? at[j].mag_nT : null);
  const bias = result.batch ? result.batch.mag_bias_nT : result.calibration.mag_bias_nT;
  const calibrated = (j) => {
    const m = mag(j);
    return m && m.every(finite) ? norm([m[0] - bias[0], m[1] - bias[1], m[2] - bias[2]]) : null;
  };
  chart(box, {
    id: "field_magnitude",
    title: "Field magnitude: measured vs IGRF-14",
    unit: "nT",
    x,
    lines: [
      { label: "|B| measured", values: x.map((_, j) => norm(mag(j))), colour: RED, width: 1 },
      { label: "|B − ΔB| calibrated", values: x.map((_, j) => calibrated(j)), colour: AXIS[0], width: 2 },
      { label: "|B| IGRF-14", values: series.igrf_total_nT, colour: GREY, dash: DASH },
    ],
  });
  if (result.mode === "calibration_only" || !series.batch_mag_model_nT || !series.batch_mag_model_nT.length) return;
  const model = series.batch_mag_model_nT;
  chart(box, {
    id: "field_components",
    title: "Field in body axes: measured vs model A·B_O + ΔB (batch)",
    unit: "nT",
    x,
    lines: NAMES.flatMap((n, i) => [
      { label: `B${n} measured`, values: x.map((_, j) => comp(mag(j), i)), colour: AXIS[i], width: 1.5 },
      { label: `B${n} model`, values: model.map((v) => v[i]), colour: AXIS[i], dash: DASH, width: 1 },
    ]),
  });
  chart(box, {
    id: "residuals",
    title: "Residuals: measured − model",
    unit: "nT",
    x,
    lines: NAMES.map((n, i) => ({
      label: `ΔB${n}`,
      values: x.map((_, j) => {
        const m = comp(mag(j), i);
        return m == null ? null : m - model[j][i];
      }),
      colour: AXIS[i],
      width: 1,
    })),
  });
  const unit = (v) => {
    const n = norm(v);
    return n ? v.map((c) => c / n) : null;
  };
  const less = (v) => (v && v.every(finite) ? [v[0] - bias[0], v[1] - bias[1], v[2] - bias[2]] : null);
  const bMeas = x.map((_, j) => unit(less(mag(j)))),
    bModel = model.map((v) => unit(less(v)));
  chart(box, {
    id: "unit_vectors",
    title: "Unit vector of the field in body axes: measured vs model",
    unit: "",
    x,
    lines: NAMES.flatMap((n, i) => [
      { label: `b${n} measured`, values: bMeas.map((v) => comp(v, i)), colour: AXIS[i], width: 1.5 },
      { label: `b${n} model`, values: bModel.map((v) => comp(v, i)), colour: AXIS[i], dash: DASH, width: 1 },
    ]),
  });
  chart(box, {
    id: "quaternion",
    title: "Attitude quaternion (orbital → body, scalar last)",
    unit: "",
    x,
    lines: [0, 1, 2, 3].flatMap((i) => [
      { label: `q${i + 1} batch`, values: series.batch_q.map((q) => q[i]), colour: AXIS[i], width: 2 },
      ...(series.smoother_q && series.smoother_q.length
        ? [
            {
              label: `q${i + 1} smoother`,
              values: series.smoother_q.map((q) => q[i]),
              colour: AXIS[i],
              dash: DASH,
              width: 1,
            },
          ]
        : []),
    ]),
  });
  const gb = result.gyro_bias_dps;
  const gyro = (j, i) => comp(at[j] && at[j].gyro_dps, i);
  const hasGyro = x.some((_, j) => gyro(j, 0) != null);
  chart(box, {
    id: "angular_velocity",
    title: "Angular velocity: reconstructed vs gyro, before and after bias removal",
    unit: "deg/s",
    x,
    lines: NAMES.flatMap((n, i) => [
      { label: `Ω${n} reconstructed`, values: series.batch_omega_abs_dps.map((w) => w[i]), colour: AXIS[i], width: 2 },
      ...(hasGyro
        ? [{ label: `gyro ${n}`, values: x.map((_, j) => gyro(j, i)), colour: AXIS[i], dash: DASH, width: 1 }]
        : []),
      ...(hasGyro && gb
        ? [
            {
              label: `gyro − Δω ${n}`,
              values: x.map((_, j) => {
                const g = gyro(j, i);
                return g == null ? null : g - gb[i];
              }),
              colour: AXIS[i],
              dash: DOT,
              width: 1.5,
            },
          ]
        : []),
    ]),
  });
  const eb = series.ekf_mag_bias_nT,
    es = series.ekf_mag_bias_sigma_nT;
  if (eb && eb.length) {
    NAMES.forEach((n, i) => {
      chart(box, {
        id: `ekf_bias_${n}`,
        title: `Magnetometer bias ΔB${n}: EKF with ±3σ`,
        unit: "nT",
        x,
        robust: true,
        lines: [
          { label: `ΔB${n} EKF`, values: eb.map((v) => v[i]), colour: AXIS[i], width: 2 },
          { label: "+3σ", values: eb.map((v, j) => v[i] + 3 * es[j][i]), colour: AXIS[i] + "66", width: 1 },
          { label: "−3σ", values: eb.map((v, j) => v[i] - 3 * es[j][i]), colour: AXIS[i] + "66", width: 1 },
          ...(result.batch
            ? [{ label: `ΔB${n} batch`, values: x.map(() => bias[i]), colour: GREY, dash: DASH, width: 1 }]
            : []),
        ],
        bands: [[2, 3, AXIS[i] + "33"]],
      });
    });
  }
  const sm = series.smoother_attitude_sigma_deg;
  chart(box, {
    id: "attitude_sigma",
    title: "Attitude uncertainty (1σ)",
    unit: "deg",
    x,
    lines: [
      { label: "batch", values: series.batch_attitude_sigma_deg, colour: GREY, width: 2 },
      ...(sm && sm.length
        ? NAMES.map((n, i) => ({
            label: `smoother ${n}`,
            values: sm.map((v) => v[i]),
            colour: AXIS[i],
            dash: DASH,
            width: 1,
          }))
        : []),
    ],
  });
}

window.magopsPlots = { run, pass };
window.dispatchEvent(new Event("magops-plots"));

// More colours than axes, for housekeeping charts of several fields of one unit.
const PALETTE = [...AXIS, GREY, RED, "#fff176", "#4db6ac"];
const DASHES = [undefined, DASH, DOT];

// The unit a decoded field's name ends with (`battery_voltage_mV` → mV), or "" (flags,
// counters): one chart per unit, so that each has its own scale.
const unitOf = (field) => {
  const m = /_(mV|mA|degC|dBm|dps|nT|s)$/.exec(field);
  return m ? m[1] : "";
};

// Housekeeping (GET /api/v1/satellites/{id}/housekeeping): the chosen fields against UTC, one
// chart per unit, every trace its own colour and dash.
export function housekeeping(box, { data }) {
  prune();
  state.t0 = data.time_utc.length ? secs(data.time_utc[0]) : null;
  state.mode = "utc";
  box.replaceChildren();
  if (!data.time_utc.length) {
    setHtml(box, html`<p class="dim">No frame carries these fields in this window.</p>`);
    return;
  }
  const x = data.time_utc.map(secs);
  const groups = new Map();
  for (const f of data.fields) {
    const u = unitOf(f);
    if (!groups.has(u)) groups.set(u, []);
    groups.get(u).push(f);
  }
  for (const [unit, fields] of groups) {
    chart(box, {
      id: `hk_${unit || "flags"}`,
      title: unit ? `Housekeeping [${unit}]` : "Flags and counters",
      unit,
      x,
      lines: fields.map((f, i) => ({
        label: f,
        values: data.columns[f],
        colour: PALETTE[i % PALETTE.length],
        dash: DASHES[Math.floor(i / PALETTE.length) % DASHES.length],
        // Beacons of two kinds interleave: a field's line joins its own frames.
        spanGaps: true,
      })),
    });
  }
}
