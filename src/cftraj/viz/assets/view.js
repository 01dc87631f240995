// The cftraj scene viewer (cftraj view): canvas drawing of the page's inlined data.
// Plain JavaScript, no library; see cftraj/viz/view_page.py.
const D = JSON.parse(document.getElementById('cftraj-data').textContent);
const COLORS = ['#2ca02c','#ff7f0e','#9467bd','#8c564b','#e377c2','#17becf'];
const HIST = '#1f77b4', TRUTH = '#d62728';
const KIND = {pred_pred:'prediction vs prediction', pred_gt:'prediction vs true neighbours',
              gt:'true futures'};
const H = D.n_hist, F = D.n_fut;
const S = {win:0, t:H-1, models:{}, samples:true, ellipses:true, truth:true, play:null,
           scale:10, cx:0, cy:0, drawn:null};
const names = Object.keys(D.windows.length ? D.windows[0].models : {});
names.forEach((n, i) => S.models[n] = true);
const color = n => COLORS[names.indexOf(n) % COLORS.length];
const $ = id => document.getElementById(id);
const cv = $('view'), ctx = cv.getContext('2d');

function W() { return D.windows[S.win]; }
function truthAt(a, t) { return t < H ? a.hist[t] : (a.fut ? a.fut[t - H] : null); }
function predAt(m, i, t) { return t < H ? W().agents[i].hist[t] : m.mean[i][t - H]; }
function path(a) { return a.hist.concat(a.fut || []); }
function headingAt(pts, t) {
  // The direction of the last move of at least 5 cm up to step t (a standing agent
  // keeps the heading it came with), else of the first one after it.
  for (let k = t; k > 0; k--) { const p = pts[k - 1], q = pts[k];
    if (p && q && Math.hypot(q[0] - p[0], q[1] - p[1]) > 0.05)
      return Math.atan2(q[1] - p[1], q[0] - p[0]); }
  for (let k = t; k + 1 < pts.length; k++) { const p = pts[k], q = pts[k + 1];
    if (p && q && Math.hypot(q[0] - p[0], q[1] - p[1]) > 0.05)
      return Math.atan2(q[1] - p[1], q[0] - p[0]); }
  return 0;
}
// The true futures' collisions are the same under every model: listed and drawn once,
// with the first model shown.
function truthShownBy(n) { return names.find(m => S.models[m]) === n; }
function px(p) { return [cv.width / 2 + (p[0] - S.cx) * S.scale,
                         cv.height / 2 - (p[1] - S.cy) * S.scale]; }
function world(x, y) { return [S.cx + (x - cv.width / 2) / S.scale,
                               S.cy - (y - cv.height / 2) / S.scale]; }

function fit() {
  let lo = [Infinity, Infinity], hi = [-Infinity, -Infinity];
  const add = p => { if (p) for (const k of [0, 1]) { lo[k] = Math.min(lo[k], p[k]);
                                                      hi[k] = Math.max(hi[k], p[k]); } };
  // Where the agents are and go: the last observed points and the futures (a long
  // history may run out of the view).
  W().agents.forEach((a, i) => { add(a.hist[H - 1]); (a.fut || []).forEach(add);
    for (const n of names) W().models[n].mean[i].forEach(add); });
  if (!isFinite(lo[0])) { lo = [-10, -10]; hi = [10, 10]; }
  S.cx = (lo[0] + hi[0]) / 2; S.cy = (lo[1] + hi[1]) / 2;
  const sx = Math.max(hi[0] - lo[0], 5) * 1.1, sy = Math.max(hi[1] - lo[1], 5) * 1.1;
  S.scale = Math.min(cv.width / sx, cv.height / sy);
}

function line(pts, style, width, dash) {
  ctx.strokeStyle = style; ctx.lineWidth = width; ctx.setLineDash(dash || []);
  ctx.beginPath(); let pen = false;
  for (const p of pts) { if (!p) { pen = false; continue; } const [x, y] = px(p);
    if (pen) ctx.lineTo(x, y); else ctx.moveTo(x, y); pen = true; }
  ctx.stroke(); ctx.setLineDash([]);
}
function body(a, p, heading, stroke, fill) {
  const [x, y] = px(p);
  ctx.strokeStyle = stroke; ctx.fillStyle = fill; ctx.lineWidth = 1.5;
  ctx.beginPath();
  if (D.geometry.kind === 'box' && a.length > 0 && a.width > 0) {
    const c = Math.cos(heading), s = Math.sin(heading), l = a.length / 2, w = a.width / 2;
    [[l, w], [l, -w], [-l, -w], [-l, w]].forEach(([u, v], k) => {
      const q = px([p[0] + u * c - v * s, p[1] + u * s + v * c]);
      k ? ctx.lineTo(q[0], q[1]) : ctx.moveTo(q[0], q[1]); });
    ctx.closePath();
  } else {
    const r = D.geometry.kind === 'box' ? 1.0 : D.geometry.radius;
    ctx.arc(x, y, Math.max(r * S.scale, 2.5), 0, 2 * Math.PI);
  }
  ctx.fill(); ctx.stroke();
}
function ellipse(p, g, k, style) {
  const [sx, sy, rho] = g, a = sx * sx, c = sy * sy, b = rho * sx * sy;
  const m = (a + c) / 2, d = Math.sqrt(((a - c) / 2) ** 2 + b * b);
  const r1 = Math.sqrt(Math.max(m + d, 0)) * k, r2 = Math.sqrt(Math.max(m - d, 0)) * k;
  const ang = 0.5 * Math.atan2(2 * b, a - c), [x, y] = px(p);
  ctx.strokeStyle = style; ctx.lineWidth = 1; ctx.beginPath();
  ctx.ellipse(x, y, Math.max(r1 * S.scale, 0.5), Math.max(r2 * S.scale, 0.5), -ang, 0, 2 * Math.PI);
  ctx.stroke();
}
function marker(c, style, done) {
  const [x, y] = px([c.x, c.y]), r = 7;
  ctx.lineWidth = done ? 2.5 : 1; ctx.strokeStyle = c.kind === 'gt' ? '#000' : style;
  ctx.globalAlpha = done ? 1 : 0.45; ctx.beginPath();
  if (c.kind === 'pred_pred') { ctx.moveTo(x - r, y - r); ctx.lineTo(x + r, y + r);
    ctx.moveTo(x + r, y - r); ctx.lineTo(x - r, y + r); }
  else if (c.kind === 'pred_gt') { ctx.moveTo(x, y - r); ctx.lineTo(x + r, y);
    ctx.lineTo(x, y + r); ctx.lineTo(x - r, y); ctx.closePath(); }
  else ctx.arc(x, y, r, 0, 2 * Math.PI);
  ctx.stroke(); ctx.globalAlpha = 1;
}

function grid() {
  const step = [1, 2, 5, 10, 20, 50, 100, 200, 500].find(s => s * S.scale >= 60) || 1000;
  const [x0, y1] = world(0, 0), [x1, y0] = world(cv.width, cv.height);
  ctx.strokeStyle = '#eee'; ctx.lineWidth = 1; ctx.beginPath();
  for (let x = Math.ceil(x0 / step) * step; x <= x1; x += step) {
    const [u] = px([x, 0]); ctx.moveTo(u, 0); ctx.lineTo(u, cv.height); }
  for (let y = Math.ceil(y0 / step) * step; y <= y1; y += step) {
    const [, v] = px([0, y]); ctx.moveTo(0, v); ctx.lineTo(cv.width, v); }
  ctx.stroke();
  ctx.fillStyle = '#444'; ctx.fillRect(12, cv.height - 18, step * S.scale, 3);
  ctx.fillText(step + ' m', 12, cv.height - 24);
}

function draw() {
  const w = W(), t = S.t, drawn = {agents: [], markers: []};
  ctx.clearRect(0, 0, cv.width, cv.height); grid();
  w.agents.forEach(a => { line(a.hist, HIST, 1.5);
    if (S.truth && a.fut) line([a.hist[H - 1]].concat(a.fut), TRUTH, 1.2); });
  for (const n of names) { if (!S.models[n]) continue; const m = w.models[n], col = color(n);
    w.agents.forEach((a, i) => {
      if (S.samples && m.samples) { ctx.globalAlpha = 0.25;
        m.samples[i].forEach(s => line([a.hist[H - 1]].concat(s), col, 0.8)); ctx.globalAlpha = 1; }
      line([a.hist[H - 1]].concat(m.mean[i]), col, 1.6, [5, 3]);
      if (S.ellipses && m.gaussian && t >= H) {  // the current step's 1σ and 2σ
        const p = m.mean[i][t - H], g = m.gaussian[i][t - H];
        ctx.globalAlpha = 0.9; ellipse(p, g, 1, col); ctx.globalAlpha = 0.5;
        ellipse(p, g, 2, col); ctx.globalAlpha = 1; }
    }); }
  w.agents.forEach((a, i) => {
    const p = truthAt(a, t);
    if (p && (t < H || S.truth)) { body(a, p, headingAt(path(a), t), t < H ? HIST : TRUTH,
                                        'rgba(255,255,255,0.6)');
      drawn.agents.push({agent: i, id: a.id, model: null, x: p[0], y: p[1]}); }
    if (t >= H) for (const n of names) { if (!S.models[n]) continue;
      const m = w.models[n], q = m.mean[i][t - H];
      const pts = a.hist.concat(m.mean[i]);
      body(a, q, headingAt(pts, t), color(n), color(n) + '88');
      drawn.agents.push({agent: i, id: a.id, model: n, x: q[0], y: q[1]}); }
  });
  for (const n of names) { if (!S.models[n]) continue;
    for (const c of w.models[n].collisions) {
      if (c.kind === 'gt' && (!S.truth || !truthShownBy(n))) continue;
      const done = t - H >= c.step; marker(c, color(n), done);
      drawn.markers.push(Object.assign({model: n, shown: done}, c)); } }
  S.drawn = drawn;
  const sec = ((t - (H - 1)) * D.dt).toFixed(1);
  $('clock').textContent = (t < H ? 'history ' : 'future ') + (sec > 0 ? '+' : '') + sec + ' s';
  $('time').value = t;
  document.body.dataset.drawn = String(Number(document.body.dataset.drawn || 0) + 1);
}

function sidebar() {
  const w = W();
  let html = '';
  for (const n of names) html += `<label><input type="checkbox" data-model="${n}"` +
    `${S.models[n] ? ' checked' : ''}><span class="sw" style="background:${color(n)}"></span>` +
    `${n}: ${w.models[n].collisions.filter(c => c.kind === 'pred_pred').length} agents in ` +
    `predicted collisions</label>`;
  $('models').innerHTML = html;
  $('models').querySelectorAll('input').forEach(el => el.onchange = () => {
    S.models[el.dataset.model] = el.checked; sidebar(); draw(); });
  let hits = '';
  for (const n of names) { if (!S.models[n]) continue;
    for (const c of w.models[n].collisions) {
      if (c.kind === 'gt' && !truthShownBy(n)) continue;
      const who = c.kind === 'gt' ? 'truth' : n;
      hits += `<div data-step="${c.step}" title="${KIND[c.kind]}"><span class="sw" ` +
        `style="background:${c.kind === 'gt' ? '#000' : color(n)}"></span>${who}: agent ` +
        `${w.agents[c.agent].id}, ${c.kind.replace('_', '-')}, ` +
        `+${((c.step + 1) * D.dt).toFixed(1)} s</div>`;
    } }
  $('hits').innerHTML = hits || '<span class="muted">no collision</span>';
  $('hits').querySelectorAll('div').forEach(el => el.onclick = () => {
    S.t = H + Number(el.dataset.step); draw(); });
  $('about').textContent = `${w.agents.length} agents, ${w.label}`;
}

function setWindow(k) { S.win = k; S.t = H - 1; fit(); sidebar(); draw(); }
function resize() { const r = $('wrap').getBoundingClientRect();
  cv.width = Math.max(r.width, 100); cv.height = Math.max(r.height, 100); }

function tip(ev) {
  const r = cv.getBoundingClientRect(), mx = ev.clientX - r.left, my = ev.clientY - r.top;
  let best = null, bd = 14;
  for (const d of S.drawn.agents) { const [x, y] = px([d.x, d.y]);
    const dist = Math.hypot(x - mx, y - my); if (dist < bd) { bd = dist; best = d; } }
  const el = $('tip');
  if (!best) { el.style.display = 'none'; return; }
  const a = W().agents[best.agent];
  let text = `agent ${a.id} (${a.type}${a.focal ? ', evaluated' : ''})\n` +
    `speed ${a.speed === null ? '–' : a.speed.toFixed(1) + ' m/s'} at the last observed step`;
  for (const n of names) { const m = W().models[n];
    if (m.ade[best.agent] !== null) text += `\n${n}: ADE ${m.ade[best.agent].toFixed(2)} m, ` +
      `FDE ${m.fde[best.agent] === null ? '–' : m.fde[best.agent].toFixed(2) + ' m'}`; }
  el.textContent = text; el.style.display = 'block';
  el.style.left = (mx + 14) + 'px'; el.style.top = (my + 14) + 'px';
}

function init() {
  $('title').textContent = D.title; $('source').textContent = D.source;
  const pick = $('pick');
  D.windows.forEach((w, k) => { const o = document.createElement('option'); o.value = k;
    const pp = Object.entries(w.pred_pred).map(([n, c]) => `${n} ${c}`).join(', ');
    o.textContent = `${w.label} (collisions: ${pp})`; pick.appendChild(o); });
  pick.onchange = () => setWindow(Number(pick.value));
  const time = $('time'); time.min = 0; time.max = H + F - 1;
  time.oninput = () => { S.t = Number(time.value); draw(); };
  $('play').onclick = () => {
    if (S.play) { clearInterval(S.play); S.play = null; $('play').textContent = 'play'; return; }
    if (S.t >= H + F - 1) S.t = 0;
    $('play').textContent = 'pause';
    S.play = setInterval(() => { S.t += 1; draw();
      if (S.t >= H + F - 1) {
        clearInterval(S.play); S.play = null; $('play').textContent = 'play'; }
    }, Math.max(D.dt * 1000, 40)); };
  for (const k of ['samples', 'ellipses', 'truth']) $(k).onchange = ev => {
    S[k] = ev.target.checked; sidebar(); draw(); };
  let drag = null;
  cv.onmousedown = ev => drag = [ev.clientX, ev.clientY];
  window.onmouseup = () => drag = null;
  cv.onmousemove = ev => { if (drag) { S.cx -= (ev.clientX - drag[0]) / S.scale;
      S.cy += (ev.clientY - drag[1]) / S.scale; drag = [ev.clientX, ev.clientY]; draw(); }
    else tip(ev); };
  cv.onwheel = ev => { ev.preventDefault(); const r = cv.getBoundingClientRect();
    const [wx, wy] = world(ev.clientX - r.left, ev.clientY - r.top);
    const f = Math.exp(-ev.deltaY * 0.0015); S.scale *= f;
    S.cx = wx - (wx - S.cx) / f; S.cy = wy - (wy - S.cy) / f; draw(); };
  cv.ondblclick = () => { fit(); draw(); };
  window.onresize = () => { resize(); draw(); };
  resize();
  if (!D.windows.length) { $('about').textContent = 'no window'; return; }
  setWindow(0);
}
window.cftrajView = {state: S, data: D, draw, setWindow, fit, px};
init();
