// Zoom and pan of the painting in the studio's stage. The canvases keep the painting's
// full resolution; zoom sets their size on screen, pan scrolls the stage. A point keeps
// its place under the cursor while zooming with Ctrl + wheel.

const STEPS = [0.1, 0.125, 0.25, 1 / 3, 0.5, 2 / 3, 1, 1.5, 2, 3, 4, 6, 8];
const MIN = STEPS[0];
const MAX = STEPS[STEPS.length - 1];
const MARGIN = 16; // the stage's padding, CSS px

export class Zoom {
  constructor(stage, sheet, canvases, onChange) {
    this.stage = stage;
    this.sheet = sheet;
    this.canvases = canvases;
    this.onChange = onChange;
    this.scale = 1;
    this.size = [canvases[0].width, canvases[0].height];
  }

  // A new painting of `width × height` px: fitted to the stage if it is larger, else 1:1.
  reset(width, height) {
    this.size = [width, height];
    this.set(Math.min(1, this.fitScale()));
  }

  fitScale() {
    const [w, h] = this.size;
    const room = [this.stage.clientWidth - 2 * MARGIN, this.stage.clientHeight - 2 * MARGIN];
    return Math.max(MIN, Math.min(MAX, room[0] / w, room[1] / h));
  }

  // Zoom to `scale`, keeping the painting's point under the client point `at` (the
  // stage's centre by default) where it is on screen.
  set(scale, at = null) {
    const next = Math.max(MIN, Math.min(MAX, scale));
    const box = this.stage.getBoundingClientRect();
    const [cx, cy] = at || [box.left + this.stage.clientWidth / 2, box.top + this.stage.clientHeight / 2];
    const sheet = this.sheet.getBoundingClientRect();
    const px = (cx - sheet.left) / this.scale;
    const py = (cy - sheet.top) / this.scale;
    this.scale = next;
    const [w, h] = this.size;
    for (const c of this.canvases) {
      c.style.width = `${w * next}px`;
      c.style.height = `${h * next}px`;
    }
    // Past 200 % the painting's pixels show as pixels (the grain of the medium).
    this.sheet.classList.toggle("pixels", next >= 2);
    const moved = this.sheet.getBoundingClientRect();
    this.stage.scrollLeft += moved.left + px * next - cx;
    this.stage.scrollTop += moved.top + py * next - cy;
    this.onChange(next);
  }

  step(direction, at = null) {
    const larger = STEPS.filter((s) => s > this.scale * 1.001);
    const smaller = STEPS.filter((s) => s < this.scale / 1.001);
    const next = direction > 0 ? larger[0] || MAX : smaller[smaller.length - 1] || MIN;
    this.set(next, at);
  }

  fit() {
    this.set(this.fitScale());
  }

  pan(dx, dy) {
    this.stage.scrollLeft -= dx;
    this.stage.scrollTop -= dy;
  }
}
