// dpend_ros web view: draws what dpend_view sends and sends what the user asks.
// The WebSocket messages are specified in dpend_ros/web/protocol.py. The page keeps no
// physics: positions are the rods' ends from the angles, as physics.positions gives them.
'use strict';

// Slider ranges: what is handy to play with. The number boxes take any value, and the
// sim (not the page) decides what it accepts.
const CONTROLS = {
  m1: {label: 'm\u2081', unit: 'kg', min: 0.1, max: 10, step: 0.1},
  m2: {label: 'm\u2082', unit: 'kg', min: 0.1, max: 10, step: 0.1},
  l1: {label: 'l\u2081', unit: 'm', min: 0.1, max: 3, step: 0.05},
  l2: {label: 'l\u2082', unit: 'm', min: 0.1, max: 3, step: 0.05},
  g: {label: 'g', unit: 'm/s\u00b2', min: 0, max: 30, step: 0.1},
  initial_phi1: {label: '\u03c6\u2081(0)', unit: 'rad', min: -3.14, max: 3.14, step: 0.01},
  initial_phi2: {label: '\u03c6\u2082(0)', unit: 'rad', min: -3.14, max: 3.14, step: 0.01},
  initial_omega1: {label: '\u03c9\u2081(0)', unit: 'rad/s', min: -10, max: 10, step: 0.1},
  initial_omega2: {label: '\u03c9\u2082(0)', unit: 'rad/s', min: -10, max: 10, step: 0.1},
};
const TRAIL_SECONDS = 2.0;
const ENERGY_SECONDS = 10.0;
const OMEGA_RANGE = 15.0;  // rad/s at the portraits' edges
const BOB_DIAMETER = 0.12;  // m at 1 kg, as dpend_ros.markers draws them
const MAX_DELAYS = 20000;

// What tests and benchmarks read: the page reports its own state and timings here.
const view = window.dpendView = {
  source: 'sim',  // or 'replay', from the view's source message
  connected: false, frames: 0, draws: 0, fps: 0, delays: [], state: null, params: {},
  ghosts: [], message: '', errors: [],
};

const $ = (id) => document.getElementById(id);
let socket = null;
let nextId = 1;
const pending = new Map();  // request id -> control name
let trail = [];
let energy = [];
let portraitKey = null;
let newFrame = null;
let lastFpsTime = performance.now();
let drawsAtLastFps = 0;

// ---- The WebSocket ----------------------------------------------------------------

function connect() {
  // A view served beyond loopback needs its token; the printed URL carries it.
  const token = new URLSearchParams(location.search).get('token');
  const url = (location.protocol === 'https:' ? 'wss://' : 'ws://') + location.host + '/ws' +
    (token ? '?token=' + encodeURIComponent(token) : '');
  socket = new WebSocket(url);
  socket.onopen = () => { view.connected = true; showConnection('connected', true); };
  socket.onclose = () => {
    view.connected = false;
    showConnection('disconnected: retrying', false);
    setTimeout(connect, 1000);
  };
  socket.onmessage = (event) => receive(JSON.parse(event.data));
}

function send(message) {
  if (socket && socket.readyState === WebSocket.OPEN) {
    socket.send(JSON.stringify(message));
    return true;
  }
  say('not connected to dpend_view', true);
  return false;
}

function receive(message) {
  switch (message.type) {
    case 'hello':
      $('sim').textContent = 'sim ' + message.sim;
      break;
    case 'source':
      // A replay obeys pause only: the page hides the controls it cannot obey.
      view.source = message.kind;
      $('sim').textContent = message.kind + ' ' + message.name;
      document.body.classList.toggle('replay', message.kind === 'replay');
      break;
    case 'params':
      Object.assign(view.params, message.values);
      showParams();
      break;
    case 'frame':
      takeFrame(message);
      break;
    case 'result':
      takeResult(message);
      break;
    case 'error':
      view.errors.push(message.reason);
      say('dpend_view: ' + message.reason, true);
      break;
  }
}

function takeFrame(frame) {
  view.frames += 1;
  const s = frame.state;
  const key = [s.episode, s.m1, s.m2, s.l1, s.l2, s.g].join();
  if (key !== portraitKey) {  // a new episode or new parameters: start the clouds afresh
    portraitKey = key;
    clearPortraits();
    trail = [];
    energy = [];
  }
  for (const [t, phi1, phi2, omega1, omega2, error] of frame.samples) {
    trail.push([t, phi1, phi2]);
    energy.push([t, error]);
    plotPortrait('phase1', phi1, omega1);
    plotPortrait('phase2', phi2, omega2);
  }
  const now = s.t;
  while (trail.length && trail[0][0] < now - TRAIL_SECONDS) trail.shift();
  while (energy.length && energy[0][0] < now - ENERGY_SECONDS) energy.shift();
  view.state = s;
  view.ghosts = frame.ghosts || [];
  newFrame = frame;
  showReadouts(s);
}

function takeResult(result) {
  const name = pending.get(result.id);
  pending.delete(result.id);
  if (name !== undefined) {
    const row = $('control_' + name);
    if (row) row.classList.remove('pending');
    if (result.value !== null && result.value !== undefined) view.params[name] = result.value;
  }
  if (result.ok) {
    say(result.op === 'reset' || result.op === 'knock' ? result.reason
        : `${result.name} set to ${result.value}`, false);
  } else {
    say(`refused: ${result.reason}`, true);  // the sim's own reason
  }
  showParams();  // a refused value springs back to the one in force
}

// ---- Controls ---------------------------------------------------------------------

function buildControls() {
  const form = $('controls');
  for (const [name, c] of Object.entries(CONTROLS)) {
    const row = document.createElement('div');
    row.className = 'control';
    row.id = 'control_' + name;
    row.innerHTML = `<label for="${name}_range">${c.label}</label>` +
      `<input id="${name}_range" type="range" min="${c.min}" max="${c.max}" ` +
      `step="${c.step}">` +
      `<input id="${name}_number" type="number" step="any" aria-label="${name}">` +
      `<span>${c.unit}</span>`;
    form.appendChild(row);
    const range = row.querySelector('input[type=range]');
    const number = row.querySelector('input[type=number]');
    range.addEventListener('input', () => { number.value = range.value; });
    range.addEventListener('change', () => setParam(name, Number(range.value)));
    number.addEventListener('change', () => {
      const value = Number(number.value);
      if (number.value.trim() === '' || !Number.isFinite(value)) {
        say(`${name}: "${number.value}" is not a number`, true);
        showParams();
        return;
      }
      setParam(name, value);
    });
  }
  $('reset').addEventListener('click', () => {
    const id = nextId++;
    send({op: 'reset', id: id});
  });
  $('knock').addEventListener('click', () => {
    const id = nextId++;
    send({op: 'knock', id: id});
  });
  $('pause').addEventListener('click', () => setParam('paused', !view.params.paused));
  for (const joint of ['tau1', 'tau2']) {
    $(joint).addEventListener('input', () => {
      $(joint + '_out').textContent = Number($(joint).value).toFixed(1);
      sendEffort();
    });
  }
  $('release').addEventListener('click', () => {
    $('tau1').value = 0;
    $('tau2').value = 0;
    $('tau1_out').textContent = $('tau2_out').textContent = '0.0';
    sendEffort();
  });
}

function setParam(name, value) {
  const id = nextId++;
  if (send({op: 'set', name: name, value: value, id: id})) {
    pending.set(id, name);
    const row = $('control_' + name);
    if (row) row.classList.add('pending');
  }
}

function sendEffort() {
  send({op: 'effort', tau: [Number($('tau1').value), Number($('tau2').value)]});
}

function showParams() {
  const p = view.params;
  for (const name of Object.keys(CONTROLS)) {
    if (p[name] === undefined) continue;
    $(name + '_range').value = p[name];
    $(name + '_number').value = p[name];
  }
  $('pause').textContent = p.paused ? 'resume' : 'pause';
  if (Array.isArray(p.max_effort)) {
    p.max_effort.forEach((limit, i) => {
      const slider = $('tau' + (i + 1));
      slider.min = -limit;
      slider.max = limit;
      // A passive joint takes no torque; in lockstep the controller owns the commands.
      slider.disabled = limit === 0 || p.lockstep === true;
    });
  }
  $('release').disabled = p.lockstep === true;
  $('torques_note').textContent = p.lockstep === true ?
    'the sim is in lockstep: its controller answers every sample, so the page sends no ' +
    'torques' : '';
}

function say(text, refused) {
  view.message = text;
  const box = $('message');
  box.textContent = text;
  box.className = refused ? 'refused' : '';
}

function showConnection(text, ok) {
  const span = $('connection');
  span.textContent = text;
  span.className = ok ? 'ok' : 'bad';
}

function fmt(x, digits = 4) { return Number(x).toFixed(digits); }

function showReadouts(s) {
  $('r_t').textContent = fmt(s.t, 3);
  $('r_phi').textContent = `${fmt(s.phi1)}, ${fmt(s.phi2)}`;
  $('r_omega').textContent = `${fmt(s.omega1)}, ${fmt(s.omega2)}`;
  $('r_p').textContent = `${fmt(s.p1)}, ${fmt(s.p2)}`;
  $('r_H').textContent = fmt(s.H, 6);
  $('r_energy_error').textContent = s.energy_error.toExponential(2);
  $('r_tau').textContent = `${fmt(s.tau1, 2)}, ${fmt(s.tau2, 2)}`;
  $('r_episode').textContent = String(s.episode);
  $('r_rtf').textContent = view.params.paused ? 'paused' : fmt(s.real_time_factor, 3);
}

// ---- Drawing ----------------------------------------------------------------------

function wrap(angle) {
  return angle - 2 * Math.PI * Math.floor((angle + Math.PI) / (2 * Math.PI));
}

function clearPortraits() {
  for (const id of ['phase1', 'phase2']) {
    const canvas = $(id);
    const ctx = canvas.getContext('2d');
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    ctx.strokeStyle = '#ddd';
    ctx.beginPath();
    ctx.moveTo(canvas.width / 2, 0);
    ctx.lineTo(canvas.width / 2, canvas.height);
    ctx.moveTo(0, canvas.height / 2);
    ctx.lineTo(canvas.width, canvas.height / 2);
    ctx.stroke();
    ctx.fillStyle = '#888';
    ctx.font = '10px sans-serif';
    ctx.fillText('\u2212\u03c0', 2, canvas.height / 2 - 3);
    ctx.fillText('\u03c0 rad', canvas.width - 26, canvas.height / 2 - 3);
    ctx.fillText(`${OMEGA_RANGE} rad/s`, canvas.width / 2 + 3, 10);
  }
}

function plotPortrait(id, phi, omega) {
  // Drawn once per sample onto a canvas that keeps them: the cloud grows.
  const canvas = $(id);
  const ctx = canvas.getContext('2d');
  const x = (wrap(phi) + Math.PI) / (2 * Math.PI) * canvas.width;
  const y = (1 - (omega + OMEGA_RANGE) / (2 * OMEGA_RANGE)) * canvas.height;
  ctx.fillStyle = id === 'phase1' ? 'rgba(31, 119, 180, 0.5)' : 'rgba(214, 39, 40, 0.5)';
  ctx.fillRect(x - 0.75, y - 0.75, 1.5, 1.5);
}

function bobPositions(phi1, phi2, l1, l2) {
  const x1 = l1 * Math.sin(phi1);
  const y1 = -l1 * Math.cos(phi1);
  return [x1, y1, x1 + l2 * Math.sin(phi2), y1 - l2 * Math.cos(phi2)];
}

function drawPendulum(s) {
  const canvas = $('pendulum');
  const ctx = canvas.getContext('2d');
  const w = canvas.width;
  const h = canvas.height;
  ctx.clearRect(0, 0, w, h);
  const scale = (Math.min(w, h) / 2 - 24) / (s.l1 + s.l2);  // px per m
  const px = (x) => w / 2 + x * scale;
  const py = (y) => h / 2 - y * scale;
  // Ghosts, faint, behind the pendulum.
  ctx.lineWidth = 1;
  for (const [phi1, phi2] of view.ghosts) {
    const [x1, y1, x2, y2] = bobPositions(phi1, phi2, s.l1, s.l2);
    ctx.strokeStyle = 'rgba(120, 120, 160, 0.35)';
    ctx.beginPath();
    ctx.moveTo(px(0), py(0));
    ctx.lineTo(px(x1), py(y1));
    ctx.lineTo(px(x2), py(y2));
    ctx.stroke();
  }
  // The trail of the lower bob, fading with age.
  for (let i = 1; i < trail.length; i++) {
    const a = bobPositions(trail[i - 1][1], trail[i - 1][2], s.l1, s.l2);
    const b = bobPositions(trail[i][1], trail[i][2], s.l1, s.l2);
    ctx.strokeStyle = `rgba(214, 39, 40, ${(i / trail.length).toFixed(3)})`;
    ctx.beginPath();
    ctx.moveTo(px(a[2]), py(a[3]));
    ctx.lineTo(px(b[2]), py(b[3]));
    ctx.stroke();
  }
  const [x1, y1, x2, y2] = bobPositions(s.phi1, s.phi2, s.l1, s.l2);
  ctx.strokeStyle = '#333';
  ctx.lineWidth = 3;
  ctx.beginPath();
  ctx.moveTo(px(0), py(0));
  ctx.lineTo(px(x1), py(y1));
  ctx.lineTo(px(x2), py(y2));
  ctx.stroke();
  ctx.fillStyle = '#555';
  ctx.beginPath();
  ctx.arc(px(0), py(0), 4, 0, 2 * Math.PI);
  ctx.fill();
  for (const [x, y, m, colour] of [[x1, y1, s.m1, '#1f77b4'], [x2, y2, s.m2, '#d62728']]) {
    // Radius as the markers draw it: the volume grows with the mass.
    const r = Math.max(3, BOB_DIAMETER / 2 * Math.cbrt(m) * scale);
    ctx.fillStyle = colour;
    ctx.beginPath();
    ctx.arc(px(x), py(y), r, 0, 2 * Math.PI);
    ctx.fill();
  }
}

function drawEnergy() {
  const canvas = $('energy');
  const ctx = canvas.getContext('2d');
  const w = canvas.width;
  const h = canvas.height;
  ctx.clearRect(0, 0, w, h);
  ctx.strokeStyle = '#ddd';
  ctx.beginPath();
  ctx.moveTo(0, h / 2);
  ctx.lineTo(w, h / 2);
  ctx.stroke();
  if (energy.length < 2) return;
  let top = 0;
  for (const [, e] of energy) top = Math.max(top, Math.abs(e));
  top = top > 0 ? top : 1e-12;
  const t1 = energy[energy.length - 1][0];
  ctx.strokeStyle = '#2ca02c';
  ctx.beginPath();
  energy.forEach(([t, e], i) => {
    const x = w - (t1 - t) / ENERGY_SECONDS * w;
    const y = h / 2 - e / top * (h / 2 - 4);
    if (i === 0) ctx.moveTo(x, y); else ctx.lineTo(x, y);
  });
  ctx.stroke();
  ctx.fillStyle = '#555';
  ctx.font = '10px sans-serif';
  ctx.fillText(`\u00b1${top.toExponential(1)} J over ${ENERGY_SECONDS} s`, 4, 11);
}

function draw() {
  if (view.state !== null) {
    drawPendulum(view.state);
    drawEnergy();
  }
  if (newFrame !== null) {
    // End-to-end delay: from the sim's publishing of the newest sample to its drawing.
    view.delays.push(Date.now() / 1000 - newFrame.stamp);
    if (view.delays.length > MAX_DELAYS) view.delays.shift();
    newFrame = null;
  }
  view.draws += 1;
  const now = performance.now();
  if (now - lastFpsTime >= 1000) {
    view.fps = (view.draws - drawsAtLastFps) * 1000 / (now - lastFpsTime);
    drawsAtLastFps = view.draws;
    lastFpsTime = now;
  }
  requestAnimationFrame(draw);
}

buildControls();
clearPortraits();
connect();
requestAnimationFrame(draw);
