// Frames on demand: the page draws in an animation frame only when something asked for one (a new state, the
// view, a resize), so an idle page schedules no frames (a 60 Hz loop of empty frames was a third of an idle
// dashboard's CPU: an operator's laptop on a shift, or a tablet on battery).
const drawers = new Set();
let pending = false;

function run() {
  pending = false;
  for (const draw of drawers) draw();
}

/** Ask for one frame (many asks before it comes are one frame). */
export function requestFrame() {
  if (!pending) { pending = true; requestAnimationFrame(run); }
}

/** `draw()` runs in every frame asked for, from now on. */
export function onFrame(draw) {
  drawers.add(draw);
  requestFrame();
}

/** A frame whenever `element` changes size (a canvas sized by the layout redraws at its new size). */
export function frameOnResize(element) {
  new ResizeObserver(requestFrame).observe(element);
}
