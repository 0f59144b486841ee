// Zoom and pan of the exemplar on the canvas: image px <-> canvas CSS px.

export class View {
  constructor() {
    this.scale = 1;
    this.x = 0; // canvas px of the image's origin
    this.y = 0;
  }

  fit(imageWidth, imageHeight, canvasWidth, canvasHeight) {
    this.scale = 0.94 * Math.min(canvasWidth / imageWidth, canvasHeight / imageHeight);
    this.x = (canvasWidth - imageWidth * this.scale) / 2;
    this.y = (canvasHeight - imageHeight * this.scale) / 2;
  }

  toCanvas([ix, iy]) {
    return [this.x + ix * this.scale, this.y + iy * this.scale];
  }

  toImage([cx, cy]) {
    return [(cx - this.x) / this.scale, (cy - this.y) / this.scale];
  }

  zoomAt([cx, cy], factor) {
    const next = Math.min(40, Math.max(0.05, this.scale * factor));
    const [ix, iy] = this.toImage([cx, cy]);
    this.scale = next;
    this.x = cx - ix * next;
    this.y = cy - iy * next;
  }

  pan(dx, dy) {
    this.x += dx;
    this.y += dy;
  }
}
