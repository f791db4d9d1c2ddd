// trajax viewer: sets the embedded per-frame link poses on three.js groups; no kinematics here.
// Options in the URL's fragment: #paused (start paused), time=<s> (start there),
// hide=<grid,world,path,trace,tool> (hide those parts).
import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

function report(message) {
  console.log("trajax-viewer: " + message);
  document.title = "trajax viewer: " + message;
}
window.addEventListener("unhandledrejection", (e) => report("error: " + e.reason));

function bytes(b64) {
  const s = atob(b64);
  const out = new Uint8Array(s.length);
  for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
  return out.buffer;
}
const floats = (b64) => new Float32Array(bytes(b64));

const D = JSON.parse(document.getElementById("trajax-scene").textContent);
const options = new URLSearchParams(location.hash.slice(1));
const hidden = new Set((options.get("hide") || "").split(",").filter((s) => s));
document.getElementById("title").textContent = D.title;

const renderer = new THREE.WebGLRenderer({ antialias: true });
renderer.setPixelRatio(window.devicePixelRatio);
renderer.setSize(window.innerWidth, window.innerHeight);
document.body.prepend(renderer.domElement);

const scene = new THREE.Scene();
scene.background = new THREE.Color(0xffffff);
scene.add(new THREE.HemisphereLight(0xffffff, 0x777788, 1.6));
const sun = new THREE.DirectionalLight(0xffffff, 1.8);
sun.position.set(D.camera.position[0], D.camera.position[1] - D.camera.radius, D.camera.position[2] + D.camera.radius);
scene.add(sun);

const camera = new THREE.PerspectiveCamera(D.camera.fov, window.innerWidth / window.innerHeight, D.camera.near, D.camera.far);
camera.up.set(0, 0, 1);
camera.position.fromArray(D.camera.position);
const controls = new OrbitControls(camera, renderer.domElement);
controls.target.fromArray(D.camera.target);
controls.update();

// the world frame (the routes' frame) and the floor z = 0
const size = Math.max(1, Math.ceil(4 * D.camera.radius));
const grid = new THREE.GridHelper(size, 2 * size, 0xbbbbbb, 0xe2e2e2);
grid.rotation.x = Math.PI / 2;
grid.visible = !hidden.has("grid");
scene.add(grid);
const world = new THREE.AxesHelper(D.axis_length);
world.visible = !hidden.has("world");
scene.add(world);

// one group per robot frame {0}..{n}, placed each frame from the embedded poses
const F = D.frames.count, K = D.frames.links;
const poses = floats(D.frames.poses);
const groups = [];
for (let k = 0; k < K; k++) {
  const g = new THREE.Group();
  g.matrixAutoUpdate = false;
  scene.add(g);
  groups.push(g);
}

function geometryOf(item) {
  switch (item.type) {
    case "mesh": {
      const g = new THREE.BufferGeometry();
      g.setAttribute("position", new THREE.BufferAttribute(floats(item.positions), 3));
      const idx = bytes(item.indices);
      g.setIndex(new THREE.BufferAttribute(item.index16 ? new Uint16Array(idx) : new Uint32Array(idx), 1));
      g.computeVertexNormals();
      return g;
    }
    case "box": return new THREE.BoxGeometry(...item.size);
    case "cylinder": return new THREE.CylinderGeometry(item.radius, item.radius, item.length, 24);
    case "sphere": return new THREE.SphereGeometry(item.radius, 24, 16);
    case "capsule": return new THREE.CapsuleGeometry(item.radius, item.length, 6, 16);
  }
  throw new Error("unknown item type " + item.type);
}

let meshCount = 0;
for (const item of D.items) {
  const [r, g, b, a] = item.color;
  const material = new THREE.MeshStandardMaterial({
    color: new THREE.Color(r, g, b), opacity: a, transparent: a < 1, roughness: 0.6, metalness: 0.1,
    flatShading: item.type === "mesh", side: item.type === "mesh" ? THREE.DoubleSide : THREE.FrontSide,
  });
  const mesh = new THREE.Mesh(geometryOf(item), material);
  mesh.matrixAutoUpdate = false;
  mesh.matrix.set(...item.matrix);
  groups[item.frame].add(mesh);
  if (item.type === "mesh") meshCount++;
}

// the tool frame, fixed in frame {n}
const toolFrame = new THREE.AxesHelper(0.6 * D.axis_length);
toolFrame.matrixAutoUpdate = false;
toolFrame.matrix.set(...D.tool_matrix);
toolFrame.visible = !hidden.has("tool");
groups[K - 1].add(toolFrame);

// the planned path and the tool's trace as thin tubes (WebGL lines are one pixel wide) through points
// spaced apart in Python; segment i of a tube runs from point i to point i + 1 (three's curves are
// parametrised by arc length, which would not follow the frames), so the trace is drawn up to frame f by
// drawing its first trace_count[f] - 1 segments
class Polyline extends THREE.Curve {
  constructor(points) { super(); this.points = points; }
  getPoint(u, target = new THREE.Vector3()) {
    const n = this.points.length - 1;
    const x = Math.min(Math.max(u, 0), 1) * n, i = Math.min(Math.floor(x), n - 1);
    return target.lerpVectors(this.points[i], this.points[i + 1], x - i);
  }
  getPointAt(u, target) { return this.getPoint(u, target); }
  getTangent(u, target = new THREE.Vector3()) {
    const n = this.points.length - 1, i = Math.min(Math.floor(Math.min(Math.max(u, 0), 1) * n), n - 1);
    return target.subVectors(this.points[i + 1], this.points[i]).normalize();
  }
  getTangentAt(u, target) { return this.getTangent(u, target); }
}
const radial = 6;
function tube(flat, radius, color, opacity, visible) {
  const pts = [];
  for (let i = 0; i + 2 < flat.length; i += 3) pts.push(new THREE.Vector3(flat[i], flat[i + 1], flat[i + 2]));
  if (pts.length < 2) return null; // a point: nothing to draw
  const geometry = new THREE.TubeGeometry(new Polyline(pts), pts.length - 1, radius, radial, false);
  const mesh = new THREE.Mesh(geometry, new THREE.MeshBasicMaterial({ color, transparent: opacity < 1, opacity }));
  mesh.visible = visible;
  scene.add(mesh);
  return mesh;
}
tube(floats(D.planned), D.line_radius, 0x3d7fd9, 0.55, !hidden.has("path"));
const trace = tube(floats(D.trace), 1.6 * D.line_radius, 0xe8590c, 1.0, !hidden.has("trace"));

// the timeline: moves and dwells as bands over the slider
const t0 = D.frames.t0, dt = D.frames.dt, duration = D.frames.duration;
const bands = document.getElementById("bands");
const moveColours = ["#4c6ef5", "#2f9e44", "#ae3ec9", "#1098ad", "#f08c00"];
D.segments.forEach((s, i) => {
  const div = document.createElement("div");
  const span = Math.max(duration, 1e-12);
  div.style.left = (100 * (s.t0 - t0) / span) + "%";
  div.style.width = (100 * (s.t1 - s.t0) / span) + "%";
  div.style.background = s.kind === "dwell" ? "#adb5bd" : moveColours[i % moveColours.length];
  div.textContent = s.label;
  div.title = `${s.label}: ${s.t0.toFixed(3)} to ${s.t1.toFixed(3)} s`;
  bands.appendChild(div);
});

const slider = document.getElementById("slider");
slider.max = String(F - 1);
const clock = document.getElementById("clock");
const playButton = document.getElementById("play");
const speedSelect = document.getElementById("speed");

function segmentAt(time) {
  for (const s of D.segments) if (time <= s.t1 + 1e-12) return s;
  return D.segments[D.segments.length - 1];
}

function setFrame(f) {
  for (let k = 0; k < K; k++) {
    const o = (f * K + k) * 12;
    const p = poses;
    groups[k].matrix.set(p[o], p[o + 1], p[o + 2], p[o + 3], p[o + 4], p[o + 5], p[o + 6], p[o + 7],
      p[o + 8], p[o + 9], p[o + 10], p[o + 11], 0, 0, 0, 1);
    groups[k].matrixWorldNeedsUpdate = true;
  }
  if (trace) trace.geometry.setDrawRange(0, (D.trace_count[f] - 1) * radial * 6);
  slider.value = String(f);
  const time = t0 + f * dt;
  clock.textContent = `t = ${time.toFixed(3)} / ${(t0 + duration).toFixed(3)} s  ${segmentAt(time).label}`;
}

let playing = !options.has("paused");
let elapsed = Math.min(Math.max(parseFloat(options.get("time") || "0") - t0 || 0, 0), duration);
let last = null;
playButton.textContent = playing ? "Pause" : "Play";
playButton.addEventListener("click", () => {
  playing = !playing;
  playButton.textContent = playing ? "Pause" : "Play";
  if (playing && elapsed >= duration) elapsed = 0;
  last = null;
});
slider.addEventListener("input", () => { elapsed = Number(slider.value) * dt; });
window.addEventListener("resize", () => {
  camera.aspect = window.innerWidth / window.innerHeight;
  camera.updateProjectionMatrix();
  renderer.setSize(window.innerWidth, window.innerHeight);
});

let reported = false;
function tick(now) {
  if (playing && last !== null) {
    elapsed += (now - last) / 1000 * Number(speedSelect.value);
    if (elapsed > duration) elapsed = 0; // loop
  }
  last = now;
  setFrame(Math.min(F - 1, Math.max(0, Math.round(elapsed / dt))));
  controls.update();
  renderer.render(scene, camera);
  if (!reported) {
    reported = true;
    report(`ok frames=${F} items=${D.items.length} meshes=${meshCount} ` +
      `size=${window.innerWidth}x${window.innerHeight}`);
  }
  requestAnimationFrame(tick);
}
requestAnimationFrame(tick);
