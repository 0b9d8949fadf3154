//! The report's 3D replay: the log decimated to [`REPLAY_HZ`] as the live
//! view's own frames ([`crate::view::Frame`]), and the self-contained HTML
//! section that plays them (three.js, the scene code and the frames — one
//! JSON document — deflated and base64-encoded, unpacked by the page, the
//! scripts as `blob:` modules behind an import map): play/pause, speed, a
//! time slider in the plots' time (s since the start of the log), and the
//! figures' time axes as a second one (a click seeks, a line marks the time).

use super::analysis::Analysis;
use crate::units::coords_to_si;
use crate::view::assets::{deflated_base64, inline_modules};
use crate::view::scene::{json_string, scene, state_of_flags, Frame};
use std::fmt::Write as _;

/// Frames per second of the replay.
pub const REPLAY_HZ: f64 = 50.0;

/// The frames of the replay, one JSON object each (docs/view.md), at
/// [`REPLAY_HZ`] or the log's own rate when slower.
pub(crate) fn frames(a: &Analysis) -> Vec<String> {
    let log = a.log;
    let n = log.len();
    let step = ((1.0 / REPLAY_HZ / a.dt).round() as usize).max(1);
    let mut out = Vec::with_capacity(n / step + 1);
    let six = |cols: &[Vec<f64>; 6], i: usize| coords_to_si(std::array::from_fn(|k| cols[k][i]));
    for i in (0..n).step_by(step) {
        let label = log.label[i] as usize;
        let f = Frame {
            t: log.t[i],
            tick: log.tick[i],
            state: state_of_flags(log.flags[i]),
            segment: log.label_names.get(label).cloned().unwrap_or_default(),
            q: std::array::from_fn(|j| log.q[j][i]),
            current: std::array::from_fn(|j| log.current[j][i]),
            estimate: six(&a.estimate, i),
            target: six(&log.target, i),
        };
        out.push(f.json(a.model, None));
    }
    out
}

/// The replay's data, one JSON document: `hz`, `source`, the `scene` and
/// the `frames`.
fn document(a: &Analysis) -> String {
    let frames = frames(a);
    let mut d = String::with_capacity(frames.iter().map(|f| f.len() + 1).sum::<usize>() + 2000);
    let _ = write!(d, "{{\"hz\":{},\"source\":", REPLAY_HZ);
    json_string(&mut d, &a.log.source);
    d.push_str(",\"scene\":");
    d.push_str(&scene(a.model));
    d.push_str(",\"frames\":[");
    for (i, f) in frames.iter().enumerate() {
        if i > 0 {
            d.push_str(",\n");
        }
        d.push_str(f);
    }
    d.push_str("]}");
    d
}

/// The report's "Replay" section (HTML).
pub(crate) fn section(a: &Analysis) -> String {
    let mut h = String::from(
        "<h2>Replay</h2>\n<p>The run in 3D, from the log at 50 frames per second: \
         the legs from the measured joints through the robot's forward kinematics, \
         the platform as estimated (blue, payload orange) and the target (translucent green). \
         Drag to orbit, scroll to zoom. Time is the plots' time axis.</p>\n\
         <div class=\"mp-player\"><button id=\"mp-play\">play</button> \
         <label>speed <select id=\"mp-speed\"><option>0.25</option><option>0.5</option>\
         <option selected>1</option><option>2</option><option>4</option></select></label> \
         <input id=\"mp-time\" type=\"range\" min=\"0\" value=\"0\" step=\"1\" style=\"width:60%\"> \
         <span id=\"mp-clock\">0.000 s</span></div>\n\
         <div id=\"mp-replay\" style=\"height:540px;border:1px solid #ddd\"></div>\n\
         <script type=\"text/plain\" id=\"mp-frames\">",
    );
    h.push_str(&deflated_base64(document(a).as_bytes()));
    h.push_str("</script>\n");
    h.push_str(inline_modules());
    h.push_str(PLAYER);
    h
}

/// The player: the scene of the live page, stepped by a clock of its own,
/// the slider, and the figures' time axes as a second slider (a click on
/// one seeks; a line marks the replay's time on each).
const PLAYER: &str = r#"
<script>
(async () => {
await mpModules;
const { createView, css } = await import('mpscript/view.js');
const data = JSON.parse(await mpUnpack(document.getElementById('mp-frames').textContent));
const style = document.createElement('style');
style.textContent = css;
document.head.appendChild(style);
const view = createView(document.getElementById('mp-replay'), data.scene);
const frames = data.frames, n = frames.length;
const slider = document.getElementById('mp-time'), clock = document.getElementById('mp-clock');
const play = document.getElementById('mp-play'), speed = document.getElementById('mp-speed');
slider.max = String(Math.max(n - 1, 0));
let index = 0, playing = false, last = 0, acc = 0;
// The figures below: a click on a time axis seeks the replay to that
// time; a line over every time axis marks the replay's time.
if (document.readyState === 'loading') {
  await new Promise((r) => document.addEventListener('DOMContentLoaded', r));
}
function seek(t) {
  let lo = 0, hi = n - 1;
  while (lo < hi) { const mid = (lo + hi) >> 1; if (frames[mid].t < t) lo = mid + 1; else hi = mid; }
  if (lo > 0 && t - frames[lo - 1].t < frames[lo].t - t) lo--;
  show(lo);
}
const marks = [];
for (const img of document.querySelectorAll('img[data-time-axes]')) {
  const spec = JSON.parse(img.dataset.timeAxes);
  const [w, h] = spec.size;
  for (const [l, r, top, bottom, t0, t1] of spec.axes) {
    const el = document.createElement('div');
    el.className = 'mp-mark';
    // in the image's box, inside its 1 px border
    const at = (share) => `calc(1px + (100% - 2px) * ${share})`;
    el.style.top = at(top / h);
    el.style.height = `calc((100% - 2px) * ${(bottom - top) / h})`;
    img.parentElement.appendChild(el);
    marks.push({ el, left: (t) => at((l + (t - t0) / (t1 - t0) * (r - l)) / w), t0, t1 });
  }
  img.addEventListener('click', (e) => {
    const x = e.offsetX * w / img.clientWidth, y = e.offsetY * h / img.clientHeight;
    const a = spec.axes.find(([l, r, top, bottom]) => x >= l && x <= r && y >= top && y <= bottom);
    if (a) seek(a[4] + (x - a[0]) / (a[1] - a[0]) * (a[5] - a[4]));
  });
}
function mark(t) {
  for (const m of marks) {
    const inside = t >= m.t0 && t <= m.t1;
    m.el.style.display = inside ? '' : 'none';
    if (inside) m.el.style.left = m.left(t);
  }
}
function show(i) {
  index = Math.max(0, Math.min(n - 1, i));
  if (n === 0) return;
  view.update(frames[index]);
  slider.value = String(index);
  clock.textContent = frames[index].t.toFixed(3) + ' s';
  mark(frames[index].t);
}
function tick(now) {
  if (!playing) return;
  acc += (now - last) / 1000 * Number(speed.value) * data.hz;
  last = now;
  const step = Math.floor(acc);
  acc -= step;
  if (step > 0) show(index + step);
  if (index >= n - 1) { playing = false; play.textContent = 'play'; return; }
  requestAnimationFrame(tick);
}
function start() {
  if (index >= n - 1) show(0);
  playing = true; play.textContent = 'pause'; last = performance.now(); acc = 0;
  requestAnimationFrame(tick);
}
function pause() { playing = false; play.textContent = 'play'; }
play.addEventListener('click', () => { if (playing) pause(); else start(); });
slider.addEventListener('input', () => show(Number(slider.value)));
show(0);
window.mpReplay = { view, frames: n, show, start, pause, seek, index: () => index, time: () => frames[index].t };
})().catch((e) => {
  document.getElementById('mp-replay').textContent = 'The replay could not start: ' + e;
  throw e;
});
</script>
"#;
