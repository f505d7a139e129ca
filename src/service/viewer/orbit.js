// Orbiting a look-at camera around its target: a turn about a fixed axis (yaw) and one about the
// camera's right axis (pitch), the distance to the target kept. Plain 3-vectors as arrays.

const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const normalize = (a) => scale(a, 1 / Math.hypot(...a));

/** `v` turned by `angle` radians about the unit axis `k` (Rodrigues' formula). */
function rotate(v, k, angle) {
  const c = Math.cos(angle);
  const s = Math.sin(angle);
  return add(add(scale(v, c), scale(cross(k, v), s)), scale(k, dot(k, v) * (1 - c)));
}

/** Closest the view direction may come to the axis, so the axis stays usable as `up`. */
const MIN_POLE_ANGLE = (5 * Math.PI) / 180;

/** glTF's up. */
const Y_UP = [0, 1, 0];

/**
 * The axis to orbit `cam` ({position, target, up, yfov_deg}) about: glTF's +Y, unless the
 * camera looks along it, then its own up.
 */
export function orbitAxis(cam) {
  const forward = normalize(sub(cam.target, cam.position));
  return Math.abs(dot(forward, Y_UP)) < Math.cos(MIN_POLE_ANGLE) ? Y_UP : normalize(cam.up);
}

/**
 * `cam` turned around its target by `yaw` radians about `axis` and by `pitch` radians up
 * towards it, the pitch clamped 5 degrees short of the poles; `axis` becomes its `up`.
 */
export function orbit(cam, axis, yaw, pitch) {
  let offset = rotate(sub(cam.position, cam.target), axis, yaw);
  const polar = Math.acos(Math.max(-1, Math.min(1, dot(normalize(offset), axis))));
  const clamped = Math.max(MIN_POLE_ANGLE, Math.min(Math.PI - MIN_POLE_ANGLE, polar - pitch));
  const side = cross(axis, offset);
  if (Math.hypot(...side) > 0) offset = rotate(offset, normalize(side), clamped - polar);
  const round = (v) => v.map((x) => Number(x.toPrecision(9)));
  return { ...cam, position: round(add(cam.target, offset)), up: [...axis] };
}
