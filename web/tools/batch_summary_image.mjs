// Regenerates the README's picture of summary.html (docs/images/batch_summary.png): runs
// `dragd3d batch examples/batch.json` into a temporary folder, opens its summary.html in Debian's
// chromium and saves the title and the table as a PNG, written beside the output and renamed onto
// it, so a failed run leaves the old picture.
//   node web/tools/batch_summary_image.mjs --binary build/app/dragd3d [--out docs/images/batch_summary.png]
// Exit: 0 written, 1 failed (one line: the reason), 77 no chromium or no playwright-core.
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { CHROMIUM, CHROMIUM_ARGS, SKIP, check, loadChromium, testExitCode } from '../test/support.mjs';

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../..');

function parseArgs(argv) {
  const a = { binary: null, out: path.join(root, 'docs/images/batch_summary.png') };
  for (let i = 0; i < argv.length; i += 2) {
    const k = argv[i].replace(/^--/, '');
    check(k in a && i + 1 < argv.length, `unknown or incomplete argument ${argv[i]}`);
    a[k] = path.resolve(argv[i + 1]);
  }
  check(a.binary, 'usage: --binary B [--out PNG]');
  check(fs.existsSync(a.binary), `--binary ${a.binary}: no such file (build it: scripts/setup.sh)`);
  return a;
}

async function main() {
  const a = parseArgs(process.argv.slice(2));
  const chromium = await loadChromium('batch_summary_image');
  if (!chromium) return SKIP;
  const work = fs.mkdtempSync(path.join(os.tmpdir(), 'dragd3d-batch-image-'));
  try {
    const run = spawnSync(a.binary, ['batch', path.join(root, 'examples/batch.json'), '--out', work, '--jobs', '2',
      '--quiet'], { encoding: 'utf8', stdio: ['ignore', 'pipe', 'pipe'] });
    check(run.status === 0, `dragd3d batch exited with ${run.status}: ${(run.stdout + run.stderr).trim().split('\n').pop()}`);
    const browser = await chromium.launch({ executablePath: CHROMIUM, args: CHROMIUM_ARGS });
    try {
      const page = await browser.newPage({ viewport: { width: 1700, height: 900 } });
      await page.goto('file://' + path.join(work, 'summary.html'));
      await page.waitForFunction(() => [...document.images].every((img) => img.complete));
      const box = await page.evaluate(() => {  // the title, the note and the table, with a margin
        const r = [...document.querySelectorAll('h1, p.note, table#runs')].map((e) => e.getBoundingClientRect());
        const x = Math.min(...r.map((b) => b.left)), y = Math.min(...r.map((b) => b.top));
        return { x: Math.max(0, x - 20), y: Math.max(0, y - 20), right: Math.max(...r.map((b) => b.right)) + 20,
          bottom: Math.max(...r.map((b) => b.bottom)) + 20 };
      });
      const tmp = `${a.out}.tmp-${process.pid}.png`;
      await page.screenshot({ path: tmp, clip: { x: box.x, y: box.y, width: box.right - box.x, height: box.bottom - box.y } });
      fs.renameSync(tmp, a.out);
    } finally {
      await browser.close();
    }
    console.log(`batch_summary_image: wrote ${path.relative(process.cwd(), a.out) || a.out}`);
    return 0;
  } finally {
    fs.rmSync(work, { recursive: true, force: true });
  }
}

process.exit(await testExitCode('batch_summary_image', main));
