// The loss curve and the handle error, on a small canvas (log scale, two axes).

export class Plot {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.clear();
  }

  clear() {
    this.points = []; // {x, loss, err}
    this.offset = 0;  // a resumed job's iterations continue the x axis
    this.lastX = 0;
    this.dirty = true;
  }

  /** A new job: its iterations are plotted after the previous job's. */
  nextJob() {
    this.offset = this.lastX;
  }

  add(line) {
    const x = this.offset + (line.iteration ?? 0);
    this.lastX = x;
    this.points.push({ x, loss: line.loss, err: line.max_handle_error_pct });
    if (this.points.length > 4000) this.points = this.points.filter((_, i) => i % 2 === 0);
    this.dirty = true;
  }

  draw() {
    if (!this.dirty) return;
    this.dirty = false;
    const c = this.canvas, g = this.ctx;
    const dpr = window.devicePixelRatio || 1;
    const w = c.clientWidth, h = c.clientHeight;
    if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
      c.width = Math.round(w * dpr); c.height = Math.round(h * dpr);
    }
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    g.fillStyle = 'rgba(20,22,28,0.85)';
    g.fillRect(0, 0, w, h);
    const L = 34, R = 38, T = 16, B = 16;
    g.strokeStyle = '#555'; g.lineWidth = 1;
    g.strokeRect(L, T, w - L - R, h - T - B);
    g.font = '10px sans-serif';
    g.fillStyle = '#9ab'; g.fillText('loss', L, 11);
    g.fillStyle = '#fb6'; g.textAlign = 'right'; g.fillText('handle error % diag', w - R, 11);
    g.textAlign = 'left';
    const pts = this.points;
    if (pts.length < 1) return;
    const x0 = pts[0].x, x1 = Math.max(pts[pts.length - 1].x, x0 + 1);
    const sx = (x) => L + (x - x0) / (x1 - x0) * (w - L - R);
    const series = (key, color, side) => {
      const vals = pts.map((p) => p[key]).filter((v) => Number.isFinite(v) && v > 0);
      if (!vals.length) return;
      let lo = Math.log10(Math.min(...vals)), hi = Math.log10(Math.max(...vals));
      lo = Math.floor(lo); hi = Math.max(Math.ceil(hi), lo + 1);
      const sy = (v) => T + (hi - Math.log10(v)) / (hi - lo) * (h - T - B);
      g.strokeStyle = color; g.lineWidth = 1.5; g.beginPath();
      let started = false;
      for (const p of pts) {
        const v = p[key];
        if (!(Number.isFinite(v) && v > 0)) continue;
        if (!started) { g.moveTo(sx(p.x), sy(v)); started = true; } else g.lineTo(sx(p.x), sy(v));
      }
      g.stroke();
      g.fillStyle = color;
      g.textAlign = side === 'left' ? 'right' : 'left';
      const xl = side === 'left' ? L - 3 : w - R + 3;
      g.fillText(`1e${hi}`, xl, T + 8);
      g.fillText(`1e${lo}`, xl, h - B);
      g.textAlign = 'left';
    };
    series('loss', '#9ab', 'left');
    series('err', '#fb6', 'right');
    g.fillStyle = '#888';
    g.fillText(`${x0}`, L, h - 3);
    g.textAlign = 'right'; g.fillText(`${pts[pts.length - 1].x}`, w - R, h - 3); g.textAlign = 'left';
  }
}
