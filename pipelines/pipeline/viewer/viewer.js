// report.html's interactive 3D view (inlined by report_viewer.cc, with the pinned three.js as modules from
// data: URLs). Reads the page's #mvs2-viewer-meta (JSON) and #mvs2-viewer-cloud / #mvs2-viewer-mesh (base64
// binary, layouts in report_viewer.cc) and draws the fused cloud, the mesh and the cameras as frusta. It renders
// on demand (after a change), never in a loop.
//
// State for tests and users: body[data-viewer] is "loading", then "ready" after the first frame, "no-webgl"
// (the fixed renderings stay the view) or "error: ...". body[data-viewer-frames] counts frames drawn.
// window.mvs2Viewer has cameraOnScreen(i) ({x, y} in canvas pixels; null when off screen, undefined past the
// last camera) and select(i).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const body = document.body;
const status = document.getElementById('viewer-status');

function setState(state, message) {
  body.dataset.viewer = state;
  if (message !== undefined) status.textContent = message;
  status.style.display = message ? 'block' : 'none';
}

function decodeBase64(id) {
  const element = document.getElementById(id);
  if (!element) return null;
  const text = atob(element.textContent.trim());
  const bytes = new Uint8Array(text.length);
  for (let i = 0; i < text.length; ++i) bytes[i] = text.charCodeAt(i);
  return bytes.buffer;
}

// An approximation of the TURBO colour map (Mikhailov 2019, polynomial fit), t in [0, 1].
function turbo(t) {
  t = Math.min(1, Math.max(0, t));
  const r = 0.13572138 + t * (4.6153926 + t * (-42.66032258 + t * (132.13108234 + t * (-152.94239396 + t * 59.28637943))));
  const g = 0.09140261 + t * (2.19418839 + t * (4.84296658 + t * (-14.18503333 + t * (4.27729857 + t * 2.82956604))));
  const b = 0.1066733 + t * (12.64194608 + t * (-60.58204836 + t * (110.36276771 + t * (-89.90310912 + t * 27.34824973))));
  return [r, g, b].map((v) => Math.round(255 * Math.min(1, Math.max(0, v))));
}

function main() {
  const meta = JSON.parse(document.getElementById('mvs2-viewer-meta').textContent);
  const container = document.getElementById('viewer');
  const canvas = container.querySelector('canvas');
  if (!document.createElement('canvas').getContext('webgl2')) {
    setState('no-webgl', 'This browser has no WebGL 2, so the interactive view is off; the fixed renderings ' +
      'below show the cloud.');
    return;
  }
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x202024);

  // Everything quantized is drawn inside `data`: unit-cube coordinates scaled back to the scene.
  const data = new THREE.Group();
  data.position.fromArray(meta.origin);
  data.scale.setScalar(meta.extent);
  scene.add(data);

  // The cloud: positions (uint16 x3), colours (uint8 x3), normals (int8 x3), views (uint8) for n points.
  const n = meta.points;
  const cloud = decodeBase64('mvs2-viewer-cloud');
  const positions = new Uint16Array(cloud, 0, 3 * n);
  const rgb = new Uint8Array(cloud, 6 * n, 3 * n);
  const normals = new Int8Array(cloud, 9 * n, 3 * n);
  const viewCounts = new Uint8Array(cloud, 12 * n, n);
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3, true));
  const colorings = { rgb: new THREE.BufferAttribute(rgb, 3, true) };
  geometry.setAttribute('color', colorings.rgb);
  const material = new THREE.PointsMaterial({ size: 2, sizeAttenuation: false, vertexColors: true });
  const points = new THREE.Points(geometry, material);
  points.frustumCulled = false;
  data.add(points);

  const legend = document.getElementById('viewer-legend');
  function coloring(mode) {
    if (!colorings[mode]) {
      const colors = new Uint8Array(3 * n);
      if (mode === 'normal') {
        for (let i = 0; i < 3 * n; ++i) colors[i] = Math.round(127.5 + normals[i]);
      } else {
        const lo = 2, hi = Math.max(lo + 1, meta.max_views);
        for (let i = 0; i < n; ++i) colors.set(turbo((viewCounts[i] - lo) / (hi - lo)), 3 * i);
      }
      colorings[mode] = new THREE.BufferAttribute(colors, 3, true);
    }
    geometry.setAttribute('color', colorings[mode]);
    legend.textContent = mode === 'views' ? 'blue: 2 views ... red: ' + Math.max(3, meta.max_views) + ' views'
      : mode === 'normal' ? 'x, y, z of the normal as red, green, blue' : '';
  }

  // The mesh, when the pipeline made one: positions (uint16 x3), colours (uint8 x3), then uint32 triangles.
  let mesh = null;
  const meshBuffer = decodeBase64('mvs2-viewer-mesh');
  if (meshBuffer) {
    const nv = meta.mesh_vertices, nt = meta.mesh_triangles;
    const offset = Math.ceil((9 * nv) / 4) * 4;
    const meshGeometry = new THREE.BufferGeometry();
    meshGeometry.setAttribute('position', new THREE.BufferAttribute(new Uint16Array(meshBuffer, 0, 3 * nv), 3, true));
    meshGeometry.setAttribute('color', new THREE.BufferAttribute(new Uint8Array(meshBuffer, 6 * nv, 3 * nv), 3, true));
    meshGeometry.setIndex(new THREE.BufferAttribute(new Uint32Array(meshBuffer, offset, 3 * nt), 1));
    meshGeometry.computeVertexNormals();
    mesh = new THREE.Mesh(meshGeometry, new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.DoubleSide }));
    mesh.visible = false;
    mesh.frustumCulled = false;
    data.add(mesh);
  }

  const camera = new THREE.PerspectiveCamera(50, 4 / 3, meta.extent * 1e-4, meta.extent * 100);
  scene.add(camera);
  scene.add(new THREE.AmbientLight(0xffffff, 0.6));
  const headlight = new THREE.DirectionalLight(0xffffff, 1.6);
  headlight.position.set(0, 0, 1);
  camera.add(headlight);

  // Cameras: a frustum per photo, depth meta.frustum, in world coordinates (R maps world to camera).
  const cams = meta.cameras.map((c) => {
    const R = new THREE.Matrix3().set(...c.R);
    const Rt = R.clone().transpose();
    const center = new THREE.Vector3().fromArray(c.center);
    const corner = (u, v) => new THREE.Vector3((u - c.K[2]) / c.K[0], (v - c.K[3]) / c.K[1], 1)
      .multiplyScalar(meta.frustum).applyMatrix3(Rt).add(center);
    return { name: c.name, center, Rt, corners: [corner(0, 0), corner(c.size[0], 0), corner(c.size[0], c.size[1]),
      corner(0, c.size[1])] };
  });
  const frustumPositions = [];
  for (const c of cams) {
    for (let k = 0; k < 4; ++k) {
      frustumPositions.push(...c.center.toArray(), ...c.corners[k].toArray());
      frustumPositions.push(...c.corners[k].toArray(), ...c.corners[(k + 1) % 4].toArray());
    }
  }
  const frustumGeometry = new THREE.BufferGeometry();
  frustumGeometry.setAttribute('position', new THREE.Float32BufferAttribute(frustumPositions, 3));
  const frustumColors = new Float32Array(frustumPositions.length);
  frustumGeometry.setAttribute('color', new THREE.BufferAttribute(frustumColors, 3));
  const frusta = new THREE.LineSegments(frustumGeometry, new THREE.LineBasicMaterial({ vertexColors: true }));
  frusta.frustumCulled = false;
  scene.add(frusta);
  let selected = -1;
  function paintFrusta() {
    for (let i = 0; i < cams.length; ++i) {
      const color = i === selected ? [0.2, 0.9, 1.0] : [1.0, 0.55, 0.1];
      for (let k = 0; k < 16; ++k) frustumColors.set(color, 3 * (16 * i + k));
    }
    frustumGeometry.attributes.color.needsUpdate = true;
  }
  paintFrusta();

  // The fusion's crop box, when the pipeline had one.
  if (meta.bbox) {
    const box = new THREE.Box3(new THREE.Vector3().fromArray(meta.bbox[0]), new THREE.Vector3().fromArray(meta.bbox[1]));
    scene.add(new THREE.Box3Helper(box, new THREE.Color(0x66cc66)));
  }

  const controls = new OrbitControls(camera, canvas);
  controls.screenSpacePanning = true;
  controls.zoomToCursor = true;
  controls.keys = { LEFT: 'ArrowLeft', UP: 'ArrowUp', RIGHT: 'ArrowRight', BOTTOM: 'ArrowDown' };
  controls.listenToKeyEvents(canvas);
  function resetView() {
    camera.up.fromArray(meta.view.up).normalize();
    camera.position.fromArray(meta.view.eye);
    controls.target.fromArray(meta.view.target);
    controls.update();
  }

  let frames = 0, pending = false;
  function render() {
    pending = false;
    renderer.render(scene, camera);
    body.dataset.viewerFrames = String(++frames);
  }
  function requestRender() {
    if (!pending) {
      pending = true;
      requestAnimationFrame(render);
    }
  }
  function resize() {
    const width = Math.max(320, container.clientWidth);
    const height = Math.round(Math.min(width * 0.75, window.innerHeight * 0.8));
    renderer.setSize(width, height, true);
    camera.aspect = width / height;
    camera.updateProjectionMatrix();
    requestRender();
  }
  controls.addEventListener('change', requestRender);
  window.addEventListener('resize', resize);

  // The controls under the canvas.
  const byId = (id) => document.getElementById(id);
  byId('viewer-color').addEventListener('change', (e) => { coloring(e.target.value); requestRender(); });
  byId('viewer-size').addEventListener('input', (e) => { material.size = Number(e.target.value); requestRender(); });
  byId('viewer-show-points').addEventListener('change', (e) => { points.visible = e.target.checked; requestRender(); });
  byId('viewer-show-cameras').addEventListener('change', (e) => { frusta.visible = e.target.checked; requestRender(); });
  if (mesh) byId('viewer-show-mesh').addEventListener('change', (e) => { mesh.visible = e.target.checked; requestRender(); });
  byId('viewer-reset').addEventListener('click', () => { resetView(); requestRender(); });

  // A click (not a drag) on or near a camera's frustum selects it: the panel shows its photo and depth map,
  // copied from the views table of the page, and a button that looks through it.
  function cameraOnScreen(i) {
    if (i < 0 || i >= cams.length) return undefined;
    if (!frusta.visible) return null;
    const rect = canvas.getBoundingClientRect();
    let best = null;
    for (const p of [cams[i].center, ...cams[i].corners]) {
      const q = p.clone().project(camera);
      if (q.z < -1 || q.z > 1) continue;
      const s = { x: (q.x + 1) / 2 * rect.width, y: (1 - q.y) / 2 * rect.height };
      if (s.x >= 0 && s.y >= 0 && s.x < rect.width && s.y < rect.height) { best = s; break; }
    }
    return best;
  }
  const panel = byId('viewer-camera');
  function select(i) {
    selected = i;
    paintFrusta();
    requestRender();
    panel.textContent = '';
    if (i < 0) { delete panel.dataset.name; return; }
    const c = cams[i];
    panel.dataset.name = c.name;
    const title = document.createElement('p');
    title.textContent = 'Camera ' + (i + 1) + ' of ' + cams.length + ': ' + c.name;
    panel.appendChild(title);
    const row = Array.from(document.querySelectorAll('#views tr.view')).find((r) => r.dataset.name === c.name);
    const cells = row ? Array.from(row.querySelectorAll('td')) : [];
    for (const [k, label] of [[1, 'photo'], [2, 'depth map']]) {
      const image = cells[k] ? cells[k].querySelector('img') : null;
      if (image) {
        const copy = image.cloneNode();
        copy.alt = label + ' ' + c.name;
        panel.appendChild(copy);
      } else {
        const missing = document.createElement('span');
        missing.className = 'missing';
        missing.textContent = 'no ' + label + ' ';
        panel.appendChild(missing);
      }
    }
    const look = document.createElement('button');
    look.type = 'button';
    look.textContent = 'look through this camera';
    look.addEventListener('click', () => {
      const forward = new THREE.Vector3(0, 0, 1).applyMatrix3(c.Rt);
      camera.up.copy(new THREE.Vector3(0, -1, 0).applyMatrix3(c.Rt));
      camera.position.copy(c.center);
      controls.target.copy(c.center).addScaledVector(forward, camera.position.distanceTo(controls.target) || meta.extent);
      controls.update();
      requestRender();
    });
    panel.appendChild(look);
  }
  let down = null;
  canvas.addEventListener('pointerdown', (e) => { down = { x: e.clientX, y: e.clientY }; });
  canvas.addEventListener('pointerup', (e) => {
    if (!down || Math.hypot(e.clientX - down.x, e.clientY - down.y) > 4) return;
    const rect = canvas.getBoundingClientRect();
    const x = e.clientX - rect.left, y = e.clientY - rect.top;
    let best = -1, bestDistance = 12;
    for (let i = 0; i < cams.length; ++i) {
      for (const p of [cams[i].center, ...cams[i].corners]) {
        const q = p.clone().project(camera);
        if (q.z < -1 || q.z > 1) continue;
        const d = Math.hypot((q.x + 1) / 2 * rect.width - x, (1 - q.y) / 2 * rect.height - y);
        if (d < bestDistance) { bestDistance = d; best = i; }
      }
    }
    if (best >= 0) select(best);
  });

  window.mvs2Viewer = { cameraOnScreen, select };
  resetView();
  resize();
  requestAnimationFrame(() => {
    render();
    setState('ready', '');
  });
}

setState('loading', 'Loading the interactive view...');
try {
  main();
} catch (e) {
  setState('error: ' + (e && e.message ? e.message : String(e)), 'The interactive view failed: ' + e +
    '. The fixed renderings below show the cloud.');
  throw e;
}
