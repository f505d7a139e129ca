// The viewer page: scene choice and upload, render settings, live progress, the image with its
// mesh overlay, light sliders and orbiting that re-render from the service's cache, a pinned
// render to compare with, and downloads.

import {
  cancelRender, deleteScene, follow, getCamera, getScene, listScenes, request, stopRender,
  submitRender, uploadScene,
} from './api.js';
import { orbit, orbitAxis } from './orbit.js';

const $ = (id) => document.getElementById(id);

/** Least time between two renders sent while a slider or an orbit drag moves. */
const THROTTLE_MS = 150;
/** Radians of orbit per pixel dragged, and per arrow key press. */
const DRAG_RADIANS = 0.01;
const KEY_RADIANS = Math.PI / 18;

const state = {
  scene: null, // the chosen scene's description (GET /v1/scenes/{id})
  home: null, // its default camera as a look-at
  axis: null, // the axis orbits turn about
  camera: null, // the camera of the next render; null: the scene's own
  lights: new Map(), // override name -> {base: [r, g, b], scale}
  shown: null, // {location, status, body} of the render on screen
  running: null, // the location of the render being waited for, which Cancel stops
  statsUrl: null,
};

function showError(message) {
  const el = $('error');
  el.textContent = message;
  el.hidden = !message;
}

function setStatus(text, fraction) {
  $('status').textContent = text;
  if (fraction !== undefined) $('progress').value = fraction;
}

/**
 * Runs renders so that only the latest request matters: `now` starts one at once, `soon` at
 * most every THROTTLE_MS with at most one in flight (later requests replace the waiting one);
 * a render that a newer one overtook is dropped (cancelled on the service) and never shown.
 */
class Latest {
  constructor(run) {
    this.run = run;
    this.issued = 0;
    this.inflight = null;
    this.pending = null;
    this.timer = null;
    this.last = -Infinity;
    this.lastBody = null;
  }

  now(body) {
    this.pending = null;
    clearTimeout(this.timer);
    this.timer = null;
    this.start(body);
  }

  soon(body) {
    this.pending = body;
    this.kick();
    this.busy();
  }

  /**
   * The user let go: the final request must not wait out the throttle. Started at once unless
   * the same request is already on its way or done.
   */
  release(body) {
    if (!this.pending && JSON.stringify(body) === this.lastBody) return;
    this.now(body);
  }

  /** Say on the images whether a render is on its way (assistive technology and tests read it). */
  busy() {
    $('views').setAttribute('aria-busy', String(Boolean(this.inflight || this.pending || this.timer)));
  }

  kick() {
    if (this.inflight || this.timer || !this.pending) return;
    const wait = Math.max(0, this.last + THROTTLE_MS - performance.now());
    this.timer = setTimeout(() => {
      this.timer = null;
      if (this.inflight || !this.pending) return;
      const body = this.pending;
      this.pending = null;
      this.start(body);
    }, wait);
  }

  start(body) {
    const seq = ++this.issued;
    const isStale = () => seq !== this.issued;
    this.last = performance.now();
    this.lastBody = JSON.stringify(body);
    const p = this.run(body, isStale)
      .catch((e) => {
        if (!isStale()) {
          showError(e.message);
          setStatus('failed');
        }
      })
      .finally(() => {
        if (this.inflight === p) {
          this.inflight = null;
          this.kick();
          this.busy();
        }
      });
    this.inflight = p;
    this.busy();
  }
}

/** What the status line says of a render on its way. */
function progressText(v) {
  const pass = v.progress.pass ? `, pass ${v.progress.pass}` : '';
  return `${v.status}: ${v.progress.phase}${pass} ${Math.round(v.progress.fraction * 100)}%`;
}

function setRunning(location) {
  state.running = location;
  $('cancel').disabled = !location;
}

const renders = new Latest(async (body, isStale) => {
  const { location } = await submitRender(body);
  if (isStale()) {
    cancelRender(location);
    return;
  }
  setRunning(location);
  try {
    const final = await follow(location, (v) => {
      if (!isStale()) setStatus(progressText(v), v.progress.fraction);
    }, isStale);
    if (!final || isStale()) return;
    if (final.status === 'cancelled') {
      setStatus('cancelled', 0);
      return;
    }
    if (final.status !== 'done') throw new Error(final.error || `render ${final.status}`);
    await show({ location, status: final, body }, isStale);
  } finally {
    if (state.running === location) setRunning(null);
  }
});

/** What the next render asks for, from the form, the sliders and the orbited camera. */
function renderBody() {
  const body = {
    scene: $('scene').value,
    width: Number($('width').value),
    height: Number($('height').value),
    quality: $('quality').value,
  };
  const solver = {};
  for (const [key, id] of [['feps', 'feps'], ['seps', 'seps'], ['aeps', 'aeps'], ['max_iterations', 'max-iterations']]) {
    const v = $(id).value.trim();
    if (v !== '') solver[key] = Number(v);
  }
  const seed = $('seed').value.trim();
  if (seed !== '') solver.seed = Number(seed);
  if (Object.keys(solver).length) body.solver = solver;
  if ($('sky-on').checked) {
    const hex = $('sky-colour').value;
    const strength = Number($('sky-strength').value);
    // The picker's sRGB colour as linear radiance, so the sky looks the colour picked.
    const linear = (c) => (c <= 0.04045 ? c / 12.92 : ((c + 0.055) / 1.055) ** 2.4);
    body.sky = [1, 3, 5].map((i) => linear(parseInt(hex.slice(i, i + 2), 16) / 255) * strength);
  }
  const exposure = Number($('exposure').value);
  if (exposure !== 0) body.exposure = exposure;
  if (state.lights.size) {
    body.lights = {};
    for (const [name, l] of state.lights) body.lights[name] = l.base.map((c) => c * l.scale);
  }
  if (state.camera) body.camera = state.camera;
  return body;
}

/** Put a finished render on screen once its image has loaded. */
async function show(render, isStale) {
  const src = imageUrl(render.location);
  await loadImage(src);
  if (isStale()) return;
  state.shown = render;
  const { status } = render;
  const image = $('image');
  image.src = src;
  image.alt = `Render ${status.id} of scene ${status.scene}`;
  const s = status.stats;
  $('caption').textContent = `${status.id} (${status.scene}, ${render.body.width}x${render.body.height}, `
    + `${render.body.quality}): ${s.elements} elements, ${s.triples} triples, cache ${s.cache}, `
    + `${s.timings_s.total.toFixed(2)} s${s.warnings.length ? `. Warnings: ${s.warnings.join(' ')}` : ''}`;
  $('stats').textContent = JSON.stringify(s, null, 2);
  setStatus(`done in ${s.timings_s.total.toFixed(2)} s (cache ${s.cache})`, 1);
  showError('');
  const name = `trirad-${status.scene}-${status.id}`;
  Object.assign($('dl-png'), { href: `${render.location}/image.png`, download: `${name}.png` });
  Object.assign($('dl-exr'), { href: `${render.location}/image.exr`, download: `${name}.exr` });
  if (state.statsUrl) URL.revokeObjectURL(state.statsUrl);
  state.statsUrl = URL.createObjectURL(new Blob([JSON.stringify(status, null, 2)], { type: 'application/json' }));
  Object.assign($('dl-stats'), { href: state.statsUrl, download: `${name}.json` });
  $('downloads').hidden = false;
  $('pin').disabled = false;
}

/** Load an image into the browser's cache; a failure throws the service's problem detail. */
async function loadImage(src) {
  const img = new Image();
  img.src = src;
  try {
    await img.decode();
  } catch {
    await request(src);
    throw new Error(`${src} is not an image the browser can show`);
  }
}

const imageUrl = (location) => `${location}/${$('mesh').checked ? 'mesh.png' : 'image.png'}`;

/** One slider per light the scene lets a render override, scaling the file's strength. */
function buildLights(scene) {
  state.lights.clear();
  const box = $('lights');
  box.replaceChildren();
  const entries = [
    ...scene.lights.map((l) => ({ name: l.material, base: l.emission, kind: 'emitter' })),
    ...scene.punctual_lights.map((l) => ({ name: l.name || l.node, base: l.intensity, kind: l.type })),
  ].filter((l) => l.name);
  if (!entries.length) {
    box.innerHTML = '<p class="note">This scene has no light a render can override.</p>';
    return;
  }
  entries.forEach((l, i) => {
    const dark = l.base.every((c) => c === 0);
    const light = { base: dark ? [1, 1, 1] : l.base, scale: dark ? 0 : 1 };
    state.lights.set(l.name, light);
    const id = `light-${i}`;
    const row = document.createElement('div');
    row.className = 'light';
    const label = document.createElement('label');
    label.htmlFor = id;
    label.textContent = `${l.name} (${l.kind})`;
    const input = Object.assign(document.createElement('input'), {
      id, type: 'range', min: '0', max: '4', step: '0.05', value: String(light.scale),
    });
    input.dataset.light = l.name;
    const out = document.createElement('output');
    out.htmlFor = id;
    out.textContent = `x${light.scale.toFixed(2)}`;
    input.addEventListener('input', () => {
      light.scale = Number(input.value);
      out.textContent = `x${light.scale.toFixed(2)}`;
      if (state.shown) renders.soon(renderBody());
    });
    input.addEventListener('change', () => {
      if (state.shown) renders.release(renderBody());
    });
    row.append(label, input, out);
    box.append(row);
  });
}

async function chooseScene(id) {
  state.scene = null;
  state.camera = null;
  try {
    const [scene, home] = await Promise.all([getScene(id), getCamera(id)]);
    if ($('scene').value !== id) return;
    Object.assign(state, { scene, home, axis: orbitAxis(home) });
    buildLights(scene);
    $('delete-scene').disabled = scene.sample;
    const warnings = scene.warnings.length ? ` Warnings: ${scene.warnings.join(' ')}` : '';
    $('scene-info').textContent = `${scene.input_patches} input patches, ${scene.materials.length} materials.${warnings}`;
    showError('');
  } catch (e) {
    showError(e.message);
  }
}

async function refreshScenes(select) {
  const scenes = await listScenes();
  const menu = $('scene');
  menu.replaceChildren(...scenes.map((s) => new Option(
    `${s.id}${s.sample ? '' : ' (uploaded)'}, ${s.input_patches} patches`, s.id,
  )));
  menu.value = select ?? (scenes.some((s) => s.id === 'cornell') ? 'cornell' : scenes[0]?.id ?? '');
  if (menu.value) await chooseScene(menu.value);
}

async function upload(file) {
  if (!/\.(gltf|glb)$/i.test(file.name)) {
    showError(`${file.name}: choose a .gltf or .glb file`);
    return;
  }
  setStatus(`uploading ${file.name}`);
  try {
    const scene = await uploadScene(file);
    await refreshScenes(scene.id);
    setStatus(`uploaded ${file.name} as ${scene.id}`);
  } catch (e) {
    showError(`${file.name}: ${e.message}`);
    setStatus('upload failed');
  }
}

/** Orbit by dragging on the image, or by the arrow keys when it has focus. */
function wireOrbit() {
  const image = $('image');
  let drag = null;
  const turn = (from, yaw, pitch) => {
    if (!state.shown || !state.home) return;
    state.camera = orbit(from, state.axis, yaw, pitch);
    renders.soon(renderBody());
  };
  image.addEventListener('pointerdown', (e) => {
    if (!state.shown || !state.home) return;
    image.setPointerCapture(e.pointerId);
    drag = { x: e.clientX, y: e.clientY, from: state.camera ?? state.home };
    e.preventDefault();
  });
  image.addEventListener('pointermove', (e) => {
    if (!drag) return;
    turn(drag.from, -(e.clientX - drag.x) * DRAG_RADIANS, (e.clientY - drag.y) * DRAG_RADIANS);
  });
  const stop = () => { drag = null; };
  image.addEventListener('pointerup', stop);
  image.addEventListener('pointercancel', stop);
  image.addEventListener('keydown', (e) => {
    const step = { ArrowLeft: [KEY_RADIANS, 0], ArrowRight: [-KEY_RADIANS, 0], ArrowUp: [0, KEY_RADIANS], ArrowDown: [0, -KEY_RADIANS] }[e.key];
    if (!step) return;
    e.preventDefault();
    turn(state.camera ?? state.home, ...step);
  });
}

function wireUpload() {
  $('file').addEventListener('change', (e) => {
    const [file] = e.target.files;
    if (file) upload(file);
    e.target.value = '';
  });
  // A file dropped beside the zone must not replace the page with itself.
  for (const type of ['dragover', 'drop']) window.addEventListener(type, (e) => e.preventDefault());
  const drop = $('drop');
  drop.addEventListener('dragover', (e) => {
    e.preventDefault();
    drop.classList.add('over');
  });
  drop.addEventListener('dragleave', () => drop.classList.remove('over'));
  drop.addEventListener('drop', (e) => {
    e.preventDefault();
    drop.classList.remove('over');
    const [file] = e.dataTransfer.files;
    if (file) upload(file);
  });
}

function wireCompare() {
  $('pin').addEventListener('click', () => {
    $('pinned-image').src = $('image').src;
    $('pinned-image').alt = `Pinned: ${$('image').alt}`;
    $('pinned-caption').textContent = `Pinned: ${$('caption').textContent}`;
    $('pinned').hidden = false;
    $('unpin').hidden = false;
  });
  $('unpin').addEventListener('click', () => {
    $('pinned').hidden = true;
    $('unpin').hidden = true;
  });
}

/** The sky and exposure controls: each change re-renders from the cache, as a light slider. */
function wireLook() {
  const rerender = (final) => {
    if (!state.shown) return;
    if (final) renders.release(renderBody());
    else renders.soon(renderBody());
  };
  $('sky-strength').addEventListener('input', () => {
    $('sky-strength-out').textContent = `x${Number($('sky-strength').value).toFixed(2)}`;
    if ($('sky-on').checked) rerender(false);
  });
  $('exposure').addEventListener('input', () => {
    $('exposure-out').textContent = `${$('exposure').value} stops`;
    rerender(false);
  });
  for (const id of ['sky-strength', 'exposure']) $(id).addEventListener('change', () => rerender(true));
  $('sky-on').addEventListener('change', () => rerender(true));
  $('sky-colour').addEventListener('change', () => {
    if ($('sky-on').checked) rerender(true);
  });
}

function wireSceneAndCancel() {
  $('cancel').addEventListener('click', async () => {
    const location = state.running;
    if (!location) return;
    try {
      await stopRender(location);
      setStatus('cancelling');
    } catch (e) {
      showError(e.message);
    }
  });
  $('delete-scene').addEventListener('click', async () => {
    const id = $('scene').value;
    if (!id || !state.scene || state.scene.sample) return;
    try {
      await deleteScene(id);
      setStatus(`deleted scene ${id}`);
      await refreshScenes();
    } catch (e) {
      showError(`${id}: ${e.message}`);
    }
  });
}

function main() {
  $('controls').addEventListener('submit', (e) => {
    e.preventDefault();
    showError('');
    setStatus('submitting', 0);
    renders.now(renderBody());
  });
  $('scene').addEventListener('change', () => chooseScene($('scene').value));
  $('mesh').addEventListener('change', async () => {
    if (!state.shown) return;
    const { location } = state.shown;
    const src = imageUrl(location);
    setStatus($('mesh').checked ? 'drawing the mesh overlay' : 'done');
    try {
      await loadImage(src);
      if (state.shown?.location === location && imageUrl(location) === src) $('image').src = src;
      setStatus('done');
    } catch (e) {
      showError(e.message);
    }
  });
  $('reset-camera').addEventListener('click', () => {
    state.camera = null;
    if (state.shown) renders.now(renderBody());
  });
  wireUpload();
  wireOrbit();
  wireLook();
  wireSceneAndCancel();
  wireCompare();
  refreshScenes().catch((e) => showError(e.message));
}

main();
