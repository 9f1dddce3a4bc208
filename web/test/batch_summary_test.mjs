// `dragd3d batch --ablations` end to end, its summary.html in Debian's chromium (issue 16, "Done
// when", third bullet): writes the paper's ablation grid for one spec (the chair case when
// ../shared exists, else --spec), runs it with --prior none, then loads summary.html and checks
// that it lists every variant, that each has a thumbnail that decoded and shows a mesh (pixels
// off the white background inside the picture's own box), and that the page's screenshot is not
// blank. The screenshot is kept as OUT/summary.png.
//   node web/test/batch_summary_test.mjs --binary B --spec SPEC --out OUT [--iterations N]
// Exit: 0 pass, 1 fail (one line: the reason), 77 skipped (no chromium or no playwright-core).
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import {
  CHROMIUM, CHROMIUM_ARGS, SKIP, check, decodePng, countNonBackground, loadChromium, testExitCode,
} from './support.mjs';

function parseArgs(argv) {
  const a = { binary: null, spec: null, out: null, iterations: 300 };
  for (let i = 0; i < argv.length; i += 2) {
    const k = argv[i].replace(/^--/, '');
    check(k in a && i + 1 < argv.length, `unknown or incomplete argument ${argv[i]}`);
    a[k] = k === 'iterations' ? Number(argv[i + 1]) : argv[i + 1];
  }
  check(a.binary && a.spec && a.out, 'usage: --binary B --spec SPEC --out OUT [--iterations N]');
  const chair = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../../../shared/cases/chair/edit.json');
  if (fs.existsSync(chair)) a.spec = chair;
  return a;
}

async function main() {
  const a = parseArgs(process.argv.slice(2));
  const chromium = await loadChromium('batch_summary_test');
  if (!chromium) return SKIP;
  fs.rmSync(a.out, { recursive: true, force: true });
  const t0 = Date.now();
  const run = spawnSync(a.binary, ['batch', '--ablations', a.spec, '--out', a.out, '--prior', 'none',
    '--iterations', String(a.iterations), '--jobs', '2', '--quiet'], { encoding: 'utf8' });
  check(run.status === 0, `dragd3d batch --ablations exited with ${run.status}: ${(run.stdout + run.stderr).trim().split('\n').pop()}`);
  const manifest = JSON.parse(fs.readFileSync(path.join(a.out, 'ablations.json'), 'utf8'));
  const variants = manifest.methods.map((m) => (typeof m === 'string' ? m : m.name));
  check(variants.length >= 7, `the ablation grid has ${variants.length} variants`);
  const summary = JSON.parse(fs.readFileSync(path.join(a.out, 'summary.json'), 'utf8'));
  const done = summary.runs.filter((r) => r.status === 'done').length;
  check(done === variants.length, `${done} of ${variants.length} runs done`);
  console.log(`batch_summary_test: ${variants.length} variants of ${path.basename(a.spec)} in ${((Date.now() - t0) / 1000).toFixed(1)} s`);

  const browser = await chromium.launch({ executablePath: CHROMIUM, args: CHROMIUM_ARGS });
  try {
    const page = await browser.newPage({ viewport: { width: 1600, height: 900 } });
    await page.goto('file://' + path.resolve(a.out, 'summary.html'));
    const groups = await page.$$eval('th.group', (ths) => ths.map((t) => t.textContent));
    check(JSON.stringify(groups) === JSON.stringify(variants), `column groups ${groups} != variants ${variants}`);
    const thumbs = await page.$$('img.thumb');
    check(thumbs.length === variants.length, `${thumbs.length} thumbnails for ${variants.length} variants`);
    for (let i = 0; i < thumbs.length; i++) {
      const ok = await thumbs[i].evaluate((img) => img.complete && img.naturalWidth > 0);
      check(ok, `thumbnail of ${variants[i]} did not decode`);
      await thumbs[i].scrollIntoViewIfNeeded();
      const img = decodePng(await thumbs[i].screenshot());
      const mesh = countNonBackground(img, [255, 255, 255]);
      check(mesh > 0.03 * img.w * img.h, `thumbnail of ${variants[i]} is blank (${mesh} of ${img.w * img.h} pixels)`);
    }
    const shot = path.join(a.out, 'summary.png');
    await page.evaluate(() => window.scrollTo(0, 0));
    await page.screenshot({ path: shot, fullPage: true });
    const full = decodePng(fs.readFileSync(shot));
    const ink = countNonBackground(full, [255, 255, 255]);
    check(ink > 0.02 * full.w * full.h, `the summary page is blank (${ink} of ${full.w * full.h} pixels)`);
    console.log(`batch_summary_test: pass (${thumbs.length} thumbnails, ${shot})`);
  } finally {
    await browser.close();
  }
  return 0;
}

process.exit(await testExitCode('batch_summary_test', main));
