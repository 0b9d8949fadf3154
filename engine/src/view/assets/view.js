// The platform's 3D scene, shared by the live page and the report's replay.
// createView(element, scene) builds it; view.update(frame) shows one frame.
// It draws on change only: a new frame, the camera moving, a resize (one
// animation frame each); an idle page draws nothing.
// Messages are described in docs/view.md. Lengths arrive in mm, W is z up.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/OrbitControls.js';

const MM = 0.001;

function box(size, color, opts = {}) {
  const geo = new THREE.BoxGeometry(size[0] * MM, size[1] * MM, size[2] * MM);
  return new THREE.Mesh(geo, new THREE.MeshStandardMaterial({ color, ...opts }));
}

function setPose(obj, p) {
  if (!p) { obj.visible = false; return; }
  obj.visible = true;
  obj.position.set(p[0] * MM, p[1] * MM, p[2] * MM);
  obj.quaternion.set(p[3], p[4], p[5], p[6]);
}

// A platform with its ball joints and payload block, in P.
function platform(scene, color, opts) {
  const g = new THREE.Group();
  const plate = box(scene.platform.size, color, opts);
  g.add(plate);
  if (scene.payload.mass > 0 || opts.transparent) {
    const block = box(scene.payload.size, opts.transparent ? color : 0xd08030, opts);
    block.position.set(scene.payload.com[0] * MM, scene.payload.com[1] * MM,
      (scene.platform.size[2] / 2 + scene.payload.size[2] / 2) * MM);
    g.add(block);
  }
  return g;
}

export function createView(el, scene) {
  el.classList.add('mp-view');
  const canvasBox = document.createElement('div');
  canvasBox.className = 'mp-canvas';
  const panel = document.createElement('div');
  panel.className = 'mp-panel';
  el.append(canvasBox, panel);

  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  canvasBox.appendChild(renderer.domElement);
  const world = new THREE.Scene();
  world.background = new THREE.Color(0xf4f5f7);
  const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 20);
  camera.up.set(0, 0, 1);
  const controls = new OrbitControls(camera, renderer.domElement);
  // One draw in the next animation frame, however many changes come first.
  let renders = 0, pending = false;
  function render() {
    pending = false;
    renders++;
    renderer.render(world, camera);
  }
  function redraw() {
    if (!pending) { pending = true; requestAnimationFrame(render); }
  }
  controls.addEventListener('change', redraw);
  const home = scene.home;
  const look = new THREE.Vector3(0, 0, home[2] * MM * 0.6);
  const resetCamera = () => {
    camera.position.set(0.75, -0.95, 0.55);
    controls.target.copy(look);
    controls.update();
    redraw();
  };
  resetCamera();
  world.add(new THREE.HemisphereLight(0xffffff, 0x8090a0, 2.0));
  const sun = new THREE.DirectionalLight(0xffffff, 1.5);
  sun.position.set(1, -1, 2);
  world.add(sun);
  const grid = new THREE.GridHelper(1.0, 20, 0xb0b4bc, 0xd8dbe0);
  grid.rotation.x = Math.PI / 2;
  grid.position.z = -0.02;
  world.add(grid);

  // The trunk, fixed.
  const body = box(scene.body.size, 0x4a5566);
  setPose(body, scene.body.pose);
  world.add(body);
  // The measured platform and the target's translucent ghost.
  const plat = platform(scene, 0x2f7fd0, {});
  const ghost = platform(scene, 0x30c060, { transparent: true, opacity: 0.3, depthWrite: false });
  world.add(plat, ghost);
  // Legs: three links each (HAA→HFE, HFE→KFE, KFE→ball), joints, ball joints.
  const linkMat = new THREE.MeshStandardMaterial({ color: 0x8a929e });
  const jointMat = new THREE.MeshStandardMaterial({ color: 0x222831 });
  const ballMat = new THREE.MeshStandardMaterial({ color: 0xe0a020 });
  const cyl = new THREE.CylinderGeometry(0.009, 0.009, 1, 12);
  const sph = new THREE.SphereGeometry(0.014, 16, 12);
  const legs = [];
  for (let i = 0; i < 4; i++) {
    const links = [0, 1, 2].map(() => new THREE.Mesh(cyl, linkMat));
    const joints = [0, 1, 2].map(() => new THREE.Mesh(sph, jointMat));
    const ball = new THREE.Mesh(sph, ballMat);
    links.concat(joints, [ball]).forEach((m) => world.add(m));
    legs.push({ links, joints, ball });
  }
  const up = new THREE.Vector3(0, 1, 0);
  const a = new THREE.Vector3(), b = new THREE.Vector3(), d = new THREE.Vector3();
  function placeLink(mesh, p, q) {
    a.set(p[0] * MM, p[1] * MM, p[2] * MM);
    b.set(q[0] * MM, q[1] * MM, q[2] * MM);
    d.subVectors(b, a);
    mesh.scale.set(1, Math.max(d.length(), 1e-6), 1);
    mesh.position.addVectors(a, b).multiplyScalar(0.5);
    mesh.quaternion.setFromUnitVectors(up, d.normalize());
  }

  // The side panel: time, state, segment, and each joint's current against its limit.
  panel.innerHTML = '<div class="mp-row"><b>t</b> <span class="mp-t">–</span> s</div>'
    + '<div class="mp-row"><b>state</b> <span class="mp-state">–</span></div>'
    + '<div class="mp-row"><b>segment</b> <span class="mp-seg">–</span></div>'
    + `<div class="mp-row"><b>current</b> (limit ±${scene.current_limit} A)</div>`
    + '<div class="mp-bars"></div><button class="mp-reset">reset camera</button>';
  const bars = panel.querySelector('.mp-bars');
  const fills = scene.joints.map((name) => {
    const row = document.createElement('div');
    row.className = 'mp-bar';
    row.innerHTML = `<span class="mp-name">${name}</span><span class="mp-track"><span class="mp-fill"></span></span><span class="mp-val"></span>`;
    bars.appendChild(row);
    return { fill: row.querySelector('.mp-fill'), val: row.querySelector('.mp-val') };
  });
  panel.querySelector('.mp-reset').addEventListener('click', resetCamera);
  const tEl = panel.querySelector('.mp-t'), stEl = panel.querySelector('.mp-state');
  const segEl = panel.querySelector('.mp-seg');

  function resize() {
    const w = canvasBox.clientWidth || 640, h = canvasBox.clientHeight || 480;
    renderer.setSize(w, h, false);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
    redraw();
  }
  window.addEventListener('resize', resize);
  resize();

  function update(f) {
    f.legs.forEach((pts, i) => {
      const leg = legs[i];
      const p = (k) => pts.slice(3 * k, 3 * k + 3);
      for (let k = 0; k < 3; k++) {
        placeLink(leg.links[k], p(k), p(k + 1));
        leg.joints[k].position.set(p(k)[0] * MM, p(k)[1] * MM, p(k)[2] * MM);
      }
      leg.ball.position.set(p(3)[0] * MM, p(3)[1] * MM, p(3)[2] * MM);
    });
    setPose(plat, f.plat);
    setPose(ghost, f.ghost);
    tEl.textContent = f.t.toFixed(3);
    stEl.textContent = f.state;
    stEl.className = 'mp-state mp-' + f.state;
    segEl.textContent = f.seg || '–';
    f.cur.forEach((c, j) => {
      const v = c == null ? 0 : c;
      const share = Math.min(Math.abs(v) / scene.current_limit, 1);
      const fill = fills[j].fill;
      fill.style.width = (50 * share) + '%';
      fill.style.left = v >= 0 ? '50%' : (50 - 50 * share) + '%';
      fill.style.background = share > 0.9 ? '#d03030' : share > 0.7 ? '#e0a020' : '#2f7fd0';
      fills[j].val.textContent = c == null ? '–' : v.toFixed(1);
    });
    redraw();
  }


  // The platform's box on the page (CSS px: left, top, right, bottom), for tests.
  const corner = new THREE.Vector3();
  function platformRegion() {
    const r = renderer.domElement.getBoundingClientRect();
    const s = scene.platform.size;
    let box = [Infinity, Infinity, -Infinity, -Infinity];
    plat.updateMatrixWorld();
    for (let k = 0; k < 8; k++) {
      corner.set((k & 1 ? 0.5 : -0.5) * s[0] * MM, (k & 2 ? 0.5 : -0.5) * s[1] * MM, (k & 4 ? 0.5 : -0.5) * s[2] * MM);
      corner.applyMatrix4(plat.matrixWorld).project(camera);
      const x = r.left + (corner.x + 1) / 2 * r.width, y = r.top + (1 - corner.y) / 2 * r.height;
      box = [Math.min(box[0], x), Math.min(box[1], y), Math.max(box[2], x), Math.max(box[3], y)];
    }
    return box;
  }
  return { update, resetCamera, renderer, platformRegion, renders: () => renders };
}

// The page's stylesheet (the live page and the report both add it).
export const css = `
.mp-view{display:flex;gap:12px;font:13px system-ui,sans-serif;color:#222}
.mp-canvas{flex:1;min-width:300px;height:100%}
.mp-canvas canvas{width:100%;height:100%;display:block}
.mp-panel{width:260px}
.mp-row{margin:4px 0}
.mp-bar{display:flex;align-items:center;gap:4px;margin:2px 0;font-size:11px}
.mp-name{width:62px}.mp-val{width:36px;text-align:right}
.mp-track{position:relative;flex:1;height:10px;background:#e4e6ea;border-left:1px solid #999;border-right:1px solid #999}
.mp-fill{position:absolute;top:0;height:100%}
.mp-safe,.mp-stopping{color:#c02020;font-weight:bold}.mp-hold{color:#b07000}
.mp-reset{margin-top:8px}
`;
