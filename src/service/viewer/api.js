// The service's HTTP API as the viewer uses it (openapi.yaml): every failure becomes an
// ApiError carrying the problem's `detail`, so the page can show the service's own words.

/** A failed request: the HTTP status and the problem+json `detail`. */
export class ApiError extends Error {
  constructor(status, detail) {
    super(detail);
    this.status = status;
  }
}

/** fetch, throwing an ApiError on any non-2xx answer. */
export async function request(path, { method = 'GET', body, type } = {}) {
  const headers = type ? { 'content-type': type } : {};
  let res;
  try {
    res = await fetch(path, { method, body, headers });
  } catch (e) {
    throw new ApiError(0, `the service cannot be reached (${e.message})`);
  }
  if (!res.ok) {
    let detail = `${res.status} ${res.statusText}`;
    try {
      const problem = await res.json();
      if (problem && typeof problem.detail === 'string') detail = problem.detail;
    } catch {
      // Not a problem body: the status line says what there is to say.
    }
    throw new ApiError(res.status, detail);
  }
  return res;
}

export const getJson = async (path) => (await request(path)).json();

/** The registered scenes: [{id, sample, input_patches}]. */
export const listScenes = async () => (await getJson('/v1/scenes')).scenes;

/** One scene's description: its emitters (`lights`) and `punctual_lights`. */
export const getScene = (id) => getJson(`/v1/scenes/${encodeURIComponent(id)}`);

/** The scene's default camera as a look-at {position, target, up, yfov_deg}. */
export const getCamera = (id) => getJson(`/viewer/scenes/${encodeURIComponent(id)}/camera`);

/** Upload a glTF file: binary (.glb, or starting with the GLB magic) or JSON. */
export async function uploadScene(file) {
  const head = new Uint8Array(await file.slice(0, 4).arrayBuffer());
  const glb = /\.glb$/i.test(file.name) || String.fromCharCode(...head) === 'glTF';
  const type = glb ? 'model/gltf-binary' : 'model/gltf+json';
  return (await request('/v1/scenes', { method: 'POST', body: file, type })).json();
}

/** Submit a render; answers its first status and the Location of its resource. */
export async function submitRender(body) {
  const res = await request('/v1/renders', {
    method: 'POST',
    body: JSON.stringify(body),
    type: 'application/json',
  });
  const status = await res.json();
  return { status, location: res.headers.get('location') || `/v1/renders/${status.id}` };
}

/** Delete a render nobody waits for any more (it stops if it runs); failures do not matter. */
export function cancelRender(location) {
  fetch(location, { method: 'DELETE' }).catch(() => {});
}

/** Stop a render the user no longer wants, keeping its record (`cancelled`). */
export const stopRender = (location) => request(`${location}/cancel`, { method: 'POST' });

/** Delete an uploaded scene (samples are read-only: the service answers 403). */
export const deleteScene = (id) => request(`/v1/scenes/${encodeURIComponent(id)}`, { method: 'DELETE' });

const TERMINAL = new Set(['done', 'failed', 'cancelled']);

/**
 * Follow a render's event stream to its end, calling onStatus with every status; resolves with
 * the terminal status, or null as soon as isStale() says nobody wants it any more (the render
 * is then cancelled). When the stream breaks, the status is polled instead.
 */
export function follow(location, onStatus, isStale) {
  return new Promise((resolve, reject) => {
    let finished = false;
    const end = (value) => {
      finished = true;
      resolve(value);
    };
    const seen = (view) => {
      if (finished) return true;
      if (isStale()) {
        if (!TERMINAL.has(view.status)) cancelRender(location);
        end(null);
        return true;
      }
      onStatus(view);
      if (TERMINAL.has(view.status)) {
        end(view);
        return true;
      }
      return false;
    };
    const poll = async () => {
      while (!finished) {
        try {
          if (seen(await getJson(location))) return;
        } catch (e) {
          finished = true;
          reject(e);
          return;
        }
        await new Promise((r) => setTimeout(r, 250));
      }
    };
    const events = new EventSource(`${location}/events`);
    events.addEventListener('status', (e) => {
      if (seen(JSON.parse(e.data))) events.close();
    });
    events.onerror = () => {
      events.close();
      poll();
    };
  });
}
