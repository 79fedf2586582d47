// mocapd's live 3D view: frames arrive as Server-Sent Events from GET /live (one JSON
// object per frame, crates/service/src/web.rs `frame_message`); the selected garment's
// estimated skeleton is drawn with three.js, each joint coloured by its validity.
// Earth frame ENU (x east, y north, z up, metres) is drawn in three.js's y-up frame.

import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const COLOURS = { valid: 0x5fd07a, fallback: 0xe7b84f, invalid: 0xe06060, held: 0x6b7480 };
const $ = (id) => document.getElementById(id);

// What a test (or a curious user) can read from the console.
const live = { frames: 0, drawn: 0, last: null, garments: [] };
window.mocapd = live;

const enu = (p) => new THREE.Vector3(p[0], p[2], -p[1]);

// --- scene ---------------------------------------------------------------------------
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
$('view').appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x15181d);
const camera = new THREE.PerspectiveCamera(45, 1, 0.05, 100);
camera.position.set(1.9, 1.5, 2.1);
const controls = new OrbitControls(camera, renderer.domElement);
controls.target.set(0, 0.95, 0);
controls.update();
scene.add(new THREE.GridHelper(6, 12, 0x3a4350, 0x262c34));
scene.add(new THREE.AxesHelper(0.3));
scene.add(new THREE.HemisphereLight(0xffffff, 0x303840, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
sun.position.set(3, 5, 2);
scene.add(sun);

const bones = new THREE.LineSegments(
  new THREE.BufferGeometry(),
  new THREE.LineBasicMaterial({ color: 0xc9d3de }),
);
// Its bounds change every frame: never culled.
bones.frustumCulled = false;
scene.add(bones);
const jointGeometry = new THREE.SphereGeometry(0.035, 16, 12);
const joints = [];
const head = new THREE.Mesh(
  new THREE.SphereGeometry(0.1, 24, 16),
  new THREE.MeshStandardMaterial({ color: 0x8fa3b8 }),
);
head.visible = false;
scene.add(head);

function resize() {
  const { clientWidth: w, clientHeight: h } = $('view');
  renderer.setSize(w, h);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);
resize();

// --- frames ----------------------------------------------------------------------------
let selected = null;
const arrivals = [];

function jointColour(joint, held) {
  if (held) return COLOURS.held;
  if (!joint.valid) return COLOURS.invalid;
  return joint.fallback ? COLOURS.fallback : COLOURS.valid;
}

function draw(message) {
  const held = message.segments === null;
  const segments = held ? live.lastSegments : message.segments;
  if (!segments) return;
  live.lastSegments = segments;
  const points = [];
  for (const s of segments) {
    points.push(enu(s.origin), enu(s.end));
    // The links from a parent's origin to its child's: collar bones, hips.
    if (s.parent !== null) points.push(enu(segments[s.parent].origin), enu(s.origin));
  }
  const positions = new Float32Array(points.flatMap((p) => [p.x, p.y, p.z]));
  bones.geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
  bones.material.color.setHex(held ? COLOURS.held : 0xc9d3de);
  // Joint k is the proximal end of segment k + 1.
  message.joints.forEach((joint, k) => {
    if (!joints[k]) {
      joints[k] = new THREE.Mesh(jointGeometry, new THREE.MeshStandardMaterial());
      scene.add(joints[k]);
    }
    const segment = segments[k + 1];
    if (segment) joints[k].position.copy(enu(segment.origin));
    joints[k].material.color.setHex(jointColour(joint, held));
  });
  const root = segments[0];
  head.position.copy(enu(root.origin).lerp(enu(root.end), 0.6));
  head.visible = true;
  live.drawn += 1;
}

function showJoints(message) {
  $('joints').replaceChildren(...message.joints.map((joint) => {
    const item = document.createElement('div');
    const dot = document.createElement('span');
    dot.className = 'dot';
    dot.style.background = '#' + jointColour(joint, !message.calibrated).toString(16).padStart(6, '0');
    item.append(dot, joint.name.replaceAll('_', ' '));
    item.title = joint.valid ? (joint.fallback ? 'fell back to the rotation chain' : 'valid') : 'a sensor is missing';
    return item;
  }));
}

function onFrame(message) {
  live.frames += 1;
  if (!live.garments.includes(message.garment)) {
    live.garments.push(message.garment);
    const option = document.createElement('option');
    option.value = option.textContent = message.garment;
    $('garment').append(option);
  }
  if (selected === null) selected = message.garment;
  if (message.garment !== selected) return;
  live.last = message;
  const now = performance.now();
  arrivals.push(now);
  while (arrivals.length && arrivals[0] < now - 1000) arrivals.shift();
  $('fps').textContent = `${arrivals.length} fps`;
  $('latency').textContent = `${message.latency_ms.toFixed(1)} ms`;
  $('frame').textContent = message.frame;
  $('estimator').textContent = message.estimator;
  const state = $('state');
  if (message.calibrated) {
    state.textContent = message.segments ? 'calibrated' : 'calibrated, a sensor is missing';
    state.className = message.segments ? 'ok' : 'wait';
  } else {
    state.textContent = 'waiting for calibration: hold a T-pose';
    state.className = 'wait';
  }
  if (live.frames % 3 === 0 || !live.drawnJoints) {
    showJoints(message);
    live.drawnJoints = true;
  }
  draw(message);
}

$('garment').addEventListener('change', (event) => {
  selected = Number(event.target.value);
});

const stream = new EventSource('/live');
stream.onmessage = (event) => onFrame(JSON.parse(event.data));
stream.onopen = () => {
  if (!live.last) $('state').textContent = 'waiting for frames…';
};
stream.onerror = () => {
  $('state').textContent = 'disconnected; retrying…';
  $('state').className = 'off';
};

// --- calibration state and commands -----------------------------------------------------
async function pollStatus() {
  try {
    const status = await (await fetch('/status')).json();
    const garment = (status.garments || []).find((g) => g.id === selected);
    const calibration = garment && garment.calibration;
    if (calibration && calibration.searching && calibration.last_rejection) {
      $('message').textContent = `calibration: ${calibration.last_rejection}`;
    } else if (calibration && calibration.heading_reset_refused) {
      $('message').textContent = `heading reset refused: ${calibration.heading_reset_refused}`;
    }
  } catch (_) {
    // The service is restarting; the stream says so.
  }
}
setInterval(pollStatus, 1000);

async function calibrate(mode) {
  const headers = { 'Content-Type': 'application/json' };
  const token = $('token').value.trim();
  if (token) headers.Authorization = `Bearer ${token}`;
  const body = { mode };
  if (selected !== null) body.garment = selected;
  const response = await fetch('/calibrate', { method: 'POST', headers, body: JSON.stringify(body) });
  const answer = await response.json().catch(() => ({}));
  if (response.status === 401) {
    $('token').style.display = 'block';
    $('message').textContent = 'this hub needs its API token: enter it and press again';
  } else if (response.ok) {
    const frame = answer.frames ? answer.frames[String(selected)] : null;
    $('message').textContent = mode === 'heading'
      ? `heading reset at frame ${frame}`
      : 'calibrating: hold a T-pose still';
  } else {
    $('message').textContent = answer.error || `HTTP ${response.status}`;
  }
}
$('calibrate').addEventListener('click', () => calibrate('pose'));
$('heading').addEventListener('click', () => calibrate('heading'));

renderer.setAnimationLoop(() => {
  controls.update();
  renderer.render(scene, camera);
});
