// The skyprobe dashboard: plain JavaScript over the documented /api/v1 API, no libraries.
'use strict';

const api = (path) => fetch(path, { cache: 'no-cache' }).then((r) => {
  if (!r.ok) return r.json().then((e) => { throw new Error(e.error ? e.error.message : r.statusText); });
  return r.json();
});
const $ = (id) => document.getElementById(id);
const el = (tag, attrs = {}, ...children) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  for (const c of children) e.append(c);
  return e;
};
const svgEl = (tag, attrs = {}, text) => {
  const e = document.createElementNS('http://www.w3.org/2000/svg', tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
};
const localTime = (iso) => (iso ? new Date(iso).toLocaleString([], { timeZone: state.timeZone }) : '—');
const bytes = (n) => (n >= 1e9 ? (n / 1e9).toFixed(1) + ' GB' : (n / 1e6).toFixed(1) + ' MB');
const fmt = (x, digits = 3) => (x === null || x === undefined ? '—' : Number(x).toPrecision(digits));

const FLAG_WORDS = {
  sun_clipped: 'the sun saturated even the shortest frame: its energy is a lower bound',
  shadows_underexposed: 'even the longest frame left some sky underexposed',
  frame_limit_reached: 'the exposure plan hit its frame limit',
  plan_extended: 'the exposure plan was extended while capturing',
  fell_back_to_paper: 'the predictive plan fell back to the paper\'s loop',
  sun_moment_mixed: 'clouds crossed the sun during the bracket: no single time describes the sun',
};

const state = { timeZone: 'UTC', status: null, latestId: null, month: null, today: null };

// ----- Now -----
function renderNow(s) {
  state.status = s;
  state.timeZone = s.time_zone || 'UTC';
  const clock = $('clock');
  clock.textContent = '';
  if (s.clock.simulated) clock.append(el('span', { class: 'sim' }, 'simulated clock'), ' ');
  clock.append(localTime(s.clock.now) + ' (' + state.timeZone + ')');
  const cam = s.camera;
  const rec = cam.recovery;
  const camText = `${cam.backend}${cam.simulated ? ' (simulated camera)' : ''} ${cam.model || ''} — ` +
    (cam.connected ? 'connected' : 'not connected') +
    (rec.ladder ? `; recovery: ${rec.step}, ${rec.consecutive_failures} consecutive failures` +
      (rec.next_retry_at ? `, next retry ${localTime(rec.next_retry_at)}` : '') : '; no recovery ladder');
  const rows = [
    ['State', el('span', { class: 'state-' + s.state, id: 'state' }, s.state_detail)],
    ['Clock', s.clock.simulated ? `simulated clock (the simulator's sky), ${Math.round(s.clock.offset_s / 3600)} h from real time, ×${s.clock.speed}` : 'real clock'],
    ['Camera', camText],
    ['Disk', `${bytes(s.disk.free_bytes)} free (floor ${bytes(s.disk.min_free_bytes)}), archive ${bytes(s.disk.archive_bytes)}`],
    ['Next probe', localTime(s.next_probe_at)],
    ['Probes today', String(s.probes_today)],
    ['Last error', s.last_error ? `${localTime(s.last_error.time)}: ${s.last_error.message}` : 'none'],
  ];
  const dl = $('now');
  dl.replaceChildren(...rows.flatMap(([k, v]) => [el('dt', {}, k), el('dd', {}, v)]));
  const last = s.last_probe ? s.last_probe.id : null;
  if (last !== state.latestId) {
    state.latestId = last;
    if (last !== null) showProbe(last, $('latest')).catch(showError($('latest')));
    loadToday().catch(showError($('chart-title')));
  }
}

const showError = (where) => (e) => { where.replaceChildren(el('p', { class: 'error' }, String(e.message || e))); };

async function poll() {
  try {
    renderNow(await api('/api/v1/status'));
  } catch (e) {
    $('now').replaceChildren(el('dt', {}, 'Error'), el('dd', { class: 'error' }, 'the daemon does not answer: ' + e.message));
  }
}

// ----- One probe (latest, or its own page) -----
function overlay(view) {
  const w = view.image.width_px, h = view.image.height_px;
  const svg = svgEl('svg', { viewBox: `0 0 ${w} ${h}`, 'aria-hidden': 'true' });
  const size = (w / 22).toFixed(1);
  for (const c of view.compass) svg.append(svgEl('text', { x: c.u * w, y: c.v * h, 'font-size': size, 'stroke-width': w / 200, 'text-anchor': 'middle', 'dominant-baseline': 'middle' }, c.label));
  const mark = (p, colour, shape) => {
    if (!p || p.u === null) return;
    const x = p.u * w, y = p.v * h, r = w / 40;
    svg.append(shape === 'ring'
      ? svgEl('circle', { cx: x, cy: y, r, fill: 'none', stroke: colour, 'stroke-width': w / 250 })
      : svgEl('path', { d: `M${x - r} ${y}h${2 * r}M${x} ${y - r}v${2 * r}`, stroke: colour, 'stroke-width': w / 250 }));
  };
  mark(view.sun.ephemeris, '#6cb6ff', 'ring');
  mark(view.sun.measured, '#e5a84b', 'cross');
  return svg;
}

async function showProbe(id, where) {
  const [p, view] = await Promise.all([api(`/api/v1/probes/${id}`), api(`/api/v1/probes/${id}/view`)]);
  const fig = el('figure', { class: 'preview' });
  const img = el('img', { src: p.jpeg ? p.jpeg.url : '', alt: `Probe ${p.id}, the whole sky at ${localTime(p.capture_start)}`, width: view.image.width_px, height: view.image.height_px });
  fig.append(el('div', { class: 'frame' }, img, overlay(view)));
  const tc = view.tone_curve;
  fig.append(el('figcaption', {}, `Tone curve: ${tc.name}: middle grey ${fmt(tc.middle_grey_cd_m2)} cd/m², white ${fmt(tc.white_cd_m2)} cd/m²; ` +
    `frames ${p.frame_count}, shutters ${shutters(p)}. Ring: the sun's ephemeris position; cross: the sun as measured.`));
  const flags = p.flags.length ? el('ul', {}, ...p.flags.map((f) => el('li', {}, FLAG_WORDS[f] || f))) : 'none';
  const sun = view.sun;
  const rows = [
    ['Probe', el('a', { href: `#/probe/${p.id}` }, `#${p.id}`)],
    ['Captured', `${localTime(p.capture_start)} – ${localTime(p.capture_end)}`],
    ['Camera', `${p.camera.backend}${p.simulated ? ' (simulated)' : ''} ${p.camera.model}`],
    ['Strategy', p.strategy],
    ['Sun (ephemeris)', `azimuth ${fmt(sun.ephemeris.azimuth_deg, 4)}°, elevation ${fmt(sun.ephemeris.elevation_deg, 3)}°`],
    ['Sun (measured)', sun.measured ? `azimuth ${fmt(sun.measured.azimuth_deg, 4)}°, elevation ${fmt(sun.measured.elevation_deg, 3)}°` : 'not visible'],
    ['Luminance', `${fmt(view.luminance_cd_m2.min)} – ${fmt(view.luminance_cd_m2.max)} cd/m²`],
    ['Flags', flags],
    ['Files', el('span', {}, el('a', { href: p.exr.url }, 'EXR'), ' · ', el('a', { href: p.jpeg ? p.jpeg.url : '#' }, 'preview JPEG'), ' · ', el('a', { href: p.url }, 'metadata (JSON)'))],
  ];
  if (p.frames) rows.push(['Frames', el('ol', {}, ...p.frames.map((f) => el('li', {}, `f/${f.f_number} ${shutter(f.shutter_s)} ISO ${f.iso} — ${f.reason}`)))]);
  const meta = el('dl', { class: 'facts meta' }, ...rows.flatMap(([k, v]) => [el('dt', {}, k), el('dd', {}, v)]));
  where.replaceChildren(fig, meta);
}
const shutter = (s) => (s >= 1 ? `${s} s` : `1/${Math.round(1 / s)} s`);
const shutters = (p) => (p.frames && p.frames.length ? `${shutter(Math.min(...p.frames.map((f) => f.shutter_s)))} to ${shutter(Math.max(...p.frames.map((f) => f.shutter_s)))}` : '—');

// ----- Today: chart and sky strip -----
function localDate(iso) {
  const d = new Date(iso);
  const parts = new Intl.DateTimeFormat('en-CA', { timeZone: state.timeZone, year: 'numeric', month: '2-digit', day: '2-digit' }).formatToParts(d);
  const get = (t) => parts.find((x) => x.type === t).value;
  return `${get('year')}-${get('month')}-${get('day')}`;
}

async function dayProbes(date) {
  let url = `/api/v1/probes?date=${date}&limit=1000`;
  const all = [];
  for (let page = 0; url && page < 20; ++page) {
    const body = await api(url);
    all.push(...body.probes);
    url = body.next || null;
  }
  return all;
}

async function loadToday() {
  if (!state.status) return;
  const date = localDate(state.status.clock.now);
  // The day's compact series: a few numbers per probe, so the page stays small on a long day.
  const day = await api(`/api/v1/days/${date}?format=series`);
  drawChart(day.columns);
  if (day.count) {
    // Revalidated by its ETag (the day's count and last probe), so a new probe shows without a reload.
    const r = await fetch(`/api/v1/days/${date}/sky-strip.jpg`, { cache: 'no-cache' });
    if (r.ok) {
      const old = $('strip').src;
      $('strip').src = URL.createObjectURL(await r.blob());
      if (old.startsWith('blob:')) URL.revokeObjectURL(old);
    }
  }
  $('h-today').textContent = `Today (${date})`;
}

const klx = (v) => `${(v / 1000).toFixed(0)} klx`;

// Each series on its own scale (stated in the legend), against local time.
function drawChart(columns) {
  const svg = $('chart');
  svg.replaceChildren();
  const W = 640, H = 220, L = 10, R = 10, T = 10, B = 24;
  if (!columns.time_utc.length) { svg.append(svgEl('text', { x: W / 2, y: H / 2, 'text-anchor': 'middle' }, 'no probes yet today')); return; }
  const t = columns.time_utc.map((s) => Date.parse(s));
  const t0 = Math.min(...t), t1 = Math.max(...t, t0 + 60000);
  const x = (v) => L + ((v - t0) / (t1 - t0)) * (W - L - R);
  const lux = [...columns['illuminance.ghi_lx'], ...columns['illuminance.dni_lx']].filter((v) => v !== null);
  const luxMax = Math.max(1000, ...lux);
  const series = [
    { name: `GHI (0–${klx(luxMax)})`, colour: '#e5a84b', values: columns['illuminance.ghi_lx'], lo: 0, hi: luxMax },
    { name: `DHI (0–${klx(luxMax)})`, colour: '#6cb6ff', values: columns['illuminance.dhi_lx'], lo: 0, hi: luxMax },
    { name: `DNI (0–${klx(luxMax)})`, colour: '#f07178', values: columns['illuminance.dni_lx'], lo: 0, hi: luxMax },
    { name: 'cloud fraction (0–1)', colour: '#c3c9d6', values: columns['clouds.fraction'], lo: 0, hi: 1 },
    { name: 'sun elevation (−10–90°)', colour: '#7fc97f', values: columns['sun.ephemeris_elevation_deg'], lo: -10, hi: 90 },
    { name: 'frames per probe (0–16)', colour: '#b48ead', values: columns.frame_count, lo: 0, hi: 16 },
  ];
  for (const s of series) {
    const y = (v) => H - B - ((Math.min(Math.max(v, s.lo), s.hi) - s.lo) / (s.hi - s.lo)) * (H - T - B);
    let d = '', pen = 'M';
    s.values.forEach((v, i) => {
      if (v === null) { pen = 'M'; return; }
      d += `${pen}${x(t[i]).toFixed(1)} ${y(v).toFixed(1)}`;
      pen = 'L';
    });
    svg.append(svgEl('path', { d, fill: 'none', stroke: s.colour, 'stroke-width': 1.5, class: 'series', 'data-name': s.name }));
  }
  for (const v of [t0, (t0 + t1) / 2, t1]) {
    svg.append(svgEl('text', { x: x(v), y: H - 6, 'text-anchor': 'middle' }, new Date(v).toLocaleTimeString([], { timeZone: state.timeZone, hour: '2-digit', minute: '2-digit' })));
  }
  $('chart-title').replaceChildren('The day\'s probes against local time: ',
    ...series.map((s) => el('span', { style: `color:${s.colour}`, class: 'legend-item' }, s.name + '  ')));
}

// ----- Archive: calendar and day grid -----
async function showMonth(month) {
  state.month = month;
  $('month-title').textContent = month;
  const body = await api('/api/v1/days');
  const counts = Object.fromEntries(body.days.filter((d) => d.date.startsWith(month)).map((d) => [d.date, d.probes]));
  const [yy, mm] = month.split('-').map(Number);
  const first = new Date(Date.UTC(yy, mm - 1, 1)).getUTCDay();
  const ndays = new Date(Date.UTC(yy, mm, 0)).getUTCDate();
  const table = $('calendar');
  const head = el('tr', {}, ...['Sun', 'Mon', 'Tue', 'Wed', 'Thu', 'Fri', 'Sat'].map((d) => el('th', { scope: 'col' }, d)));
  const rows = [head];
  let row = el('tr');
  for (let i = 0; i < first; ++i) row.append(el('td'));
  for (let day = 1; day <= ndays; ++day) {
    const date = `${month}-${String(day).padStart(2, '0')}`;
    const n = counts[date] || 0;
    row.append(el('td', {}, n ? el('a', { href: `#/archive/${date}`, 'aria-label': `${date}: ${n} probes` }, String(day), el('small', {}, String(n))) : el('span', {}, String(day))));
    if ((first + day) % 7 === 0) { rows.push(row); row = el('tr'); }
  }
  if (row.children.length) rows.push(row);
  table.replaceChildren(...rows);
}

async function showDay(date) {
  $('day-title').textContent = date;
  const probes = await dayProbes(date);
  const grid = $('grid');
  grid.replaceChildren(...probes.map((p) => el('li', {}, el('a', { href: `#/probe/${p.id}` },
    el('img', { src: `/api/v1/probes/${p.id}.jpg?size=thumb`, alt: `probe ${p.id}`, loading: 'lazy', width: 160, height: 107 }),
    new Date(p.capture_start).toLocaleTimeString([], { timeZone: state.timeZone, hour: '2-digit', minute: '2-digit' })))));
  if (!probes.length) grid.append(el('li', {}, 'no probes on this day'));
}

const shiftMonth = (month, by) => {
  const [y, m] = month.split('-').map(Number);
  const d = new Date(Date.UTC(y, m - 1 + by, 1));
  return `${d.getUTCFullYear()}-${String(d.getUTCMonth() + 1).padStart(2, '0')}`;
};

// ----- Control -----
const TOKEN_KEY = 'skyprobe.control_token';
function showControls() {
  const has = !!sessionStorage.getItem(TOKEN_KEY);
  $('controls').hidden = !has;
  $('token-form').hidden = has;
}
async function control(action) {
  const r = await fetch(`/api/v1/${action}`, { method: 'POST', headers: { Authorization: `Bearer ${sessionStorage.getItem(TOKEN_KEY)}` } });
  const body = await r.json();
  const out = $('control-result');
  if (r.ok) {
    out.className = '';
    out.textContent = `${action}: ${body.message || JSON.stringify(body)}`;
    poll();
  } else {
    out.className = 'error';
    out.textContent = `${action} refused: ${body.error.message}`;
    if (r.status === 401) { sessionStorage.removeItem(TOKEN_KEY); showControls(); }
  }
}

// ----- Routing -----
function route() {
  const hash = location.hash || '#/';
  const show = (...ids) => {
    for (const s of document.querySelectorAll('main > section')) s.hidden = !ids.includes(s.id);
  };
  let m;
  if ((m = hash.match(/^#\/probe\/(\d+)$/))) {
    show('view-probe');
    $('h-probe').textContent = `Probe #${m[1]}`;
    showProbe(m[1], $('probe')).catch(showError($('probe')));
  } else if ((m = hash.match(/^#\/archive(?:\/(\d{4}-\d{2})-(\d{2}))?$/))) {
    show('view-archive');
    const month = m[1] || state.month || (state.status ? localDate(state.status.clock.now).slice(0, 7) : new Date().toISOString().slice(0, 7));
    showMonth(month).catch(showError($('calendar')));
    if (m[1]) showDay(`${m[1]}-${m[2]}`).catch(showError($('grid')));
  } else if (hash === '#/control') {
    show('view-control', 'view-now');
    showControls();
  } else {
    show('view-now', 'view-latest', 'view-today');
  }
}

document.addEventListener('DOMContentLoaded', () => {
  $('token-form').addEventListener('submit', (e) => {
    e.preventDefault();
    sessionStorage.setItem(TOKEN_KEY, $('token').value);
    $('token').value = '';
    showControls();
  });
  $('forget').addEventListener('click', () => { sessionStorage.removeItem(TOKEN_KEY); showControls(); });
  for (const b of document.querySelectorAll('#controls [data-action]')) b.addEventListener('click', () => control(b.dataset.action));
  $('prev-month').addEventListener('click', () => showMonth(shiftMonth(state.month, -1)).catch(showError($('calendar'))));
  $('next-month').addEventListener('click', () => showMonth(shiftMonth(state.month, 1)).catch(showError($('calendar'))));
  window.addEventListener('hashchange', route);
  poll().then(route);
  setInterval(poll, 5000);
});
