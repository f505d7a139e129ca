// The viewer at GET / driven in headless Chromium (run by .ci/viewer, which starts the service):
// open, upload a scene, render it, re-light with a slider, orbit, overlay the mesh, pin, download,
// and show an API error. Every step asserts what it must see and leaves a screenshot.
//
// Environment: TRIRAD_URL (the service), PLAYWRIGHT_DIR (where playwright-core is installed),
// SCENE (a .gltf to upload), ARTEFACTS (folder for screenshots and downloads), and KEY when the
// service has API keys: the page then gets it the way a person would give it, by answering the
// browser's Basic prompt (Playwright's httpCredentials).

import assert from 'node:assert/strict';
import { mkdtempSync, mkdirSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

const { TRIRAD_URL: base, PLAYWRIGHT_DIR, SCENE, ARTEFACTS, KEY } = process.env;
const { chromium } = createRequire(import.meta.url)(PLAYWRIGHT_DIR);
const STEP_MS = 30_000;

mkdirSync(ARTEFACTS, { recursive: true });
const profile = mkdtempSync(join(tmpdir(), 'trirad-viewer-chromium-'));
const context = await chromium.launchPersistentContext(profile, {
  executablePath: '/usr/bin/chromium',
  headless: true,
  acceptDownloads: true,
  viewport: { width: 1280, height: 900 },
  ...(KEY ? { httpCredentials: { username: 'viewer', password: KEY } } : {}),
  // The network here is closed: without these Chromium waits on services it cannot reach.
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync'],
});
const page = context.pages()[0] ?? await context.newPage();
page.setDefaultTimeout(STEP_MS);

const problems = [];
page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
page.on('console', (m) => { if (m.type() === 'error') problems.push(`console: ${m.text()}`); });
// Every render the page submits (body and answered id) and every event stream it opens.
const posts = [];
const streams = [];
page.on('request', (r) => {
  if (r.url().endsWith('/events')) streams.push(r.url());
});
page.on('response', async (r) => {
  // With keys, Chromium meets each protection space's 401 challenge once before it answers it.
  if (r.status() >= 400 && !(KEY && r.status() === 401)) problems.push(`${r.status()} ${r.request().method()} ${new URL(r.url()).pathname}`);
  if (r.request().method() === 'POST' && r.url().endsWith('/v1/renders')) {
    posts.push({ body: JSON.parse(r.request().postData()), status: r.status(), id: (await r.json()).id });
  }
});

let shot = 0;
const t0 = Date.now();
async function step(name, fn) {
  const t = Date.now();
  try {
    await fn();
  } finally {
    shot += 1;
    await page.screenshot({ path: join(ARTEFACTS, `${String(shot).padStart(2, '0')}-${name}.png`), fullPage: true });
  }
  console.log(`ok ${shot} ${name} (${Date.now() - t} ms)`);
}

/** The render on screen: its id (from the PNG link), its stats and its PNG bytes. */
async function shown() {
  const href = await page.getAttribute('#dl-png', 'href');
  const stats = JSON.parse(await page.textContent('#stats'));
  // Playwright's own requests answer only the first challenge (Bearer): give Basic up front.
  const headers = KEY ? { authorization: `Basic ${Buffer.from(`viewer:${KEY}`).toString('base64')}` } : {};
  const png = await (await page.request.get(new URL(href, base).href, { headers })).body();
  return { id: href.split('/')[3], stats, png };
}

/**
 * Wait until the page shows a render other than `previous` and has none on its way, then check
 * that the one shown is the last one submitted: no stale answer replaced it.
 */
async function settled(previous) {
  await page.waitForFunction((prev) => {
    const href = document.getElementById('dl-png').getAttribute('href') || '';
    return href && !href.includes(`/${prev}/`) && document.getElementById('views').ariaBusy === 'false';
  }, previous);
  const now = await shown();
  assert.equal(now.id, posts.at(-1).id, 'the render shown is the last one submitted');
  return now;
}

try {
  if (KEY) {
    await step('key-required', async () => {
      // Without the key the page does not load, and the answer offers the browser its prompt.
      const r = await fetch(base);
      assert.equal(r.status, 401);
      assert.ok(r.headers.get('www-authenticate').includes('Basic realm="trirad"'), r.headers.get('www-authenticate'));
    });
  }

  await step('open', async () => {
    await page.goto(base);
    await page.waitForFunction(() => [...document.querySelectorAll('#scene option')].some((o) => o.value === 'cornell'));
    assert.equal(await page.title(), 'trirad viewer');
  });

  let scene;
  await step('upload', async () => {
    await page.setInputFiles('#file', SCENE);
    await page.waitForFunction(() => /^uploaded cornell\.gltf as scene-/.test(document.getElementById('status').textContent));
    scene = await page.inputValue('#scene');
    assert.match(scene, /^scene-/);
    assert.ok(await page.locator('#lights input[type=range]').count() >= 1, 'a slider per light');
    assert.match(await page.textContent('#scene-info'), /input patches/);
  });

  let first;
  await step('render', async () => {
    await page.selectOption('#quality', 'draft');
    await page.fill('#width', '128');
    await page.fill('#height', '128');
    // A bound equal to the draft preset's: the request carries it, the hierarchy is the same.
    await page.click('#controls details summary');
    await page.fill('#max-iterations', '100');
    await page.click('#render');
    first = await settled('none');
    assert.equal(posts.length, 1);
    const { body } = posts[0];
    assert.deepEqual([body.scene, body.quality, body.width, body.height, body.solver],
      [scene, 'draft', 128, 128, { max_iterations: 100 }]);
    assert.ok(streams.some((u) => u.includes(`/v1/renders/${first.id}/events`)), 'progress came from the event stream');
    assert.equal(first.stats.cache, 'miss');
    assert.deepEqual(await page.$eval('#image', (i) => [i.naturalWidth, i.naturalHeight]), [128, 128]);
    // Pinned beside the renders that follow, for comparison.
    await page.click('#pin');
    assert.equal(await page.isVisible('#pinned-image'), true);
  });

  let relit;
  await step('relight', async () => {
    const slider = page.locator('#lights input[type=range]').first();
    // Mouse events land only on what the viewport shows.
    await slider.scrollIntoViewIfNeeded();
    const box = await slider.boundingBox();
    const before = posts.length;
    const y = box.y + box.height / 2;
    // Drag the thumb from x1 (a quarter of the way) to about x2.5.
    await page.mouse.move(box.x + box.width / 4, y);
    await page.mouse.down();
    for (let i = 1; i <= 12; i += 1) {
      await page.mouse.move(box.x + box.width / 4 + (i * box.width) / 32, y);
      await page.waitForTimeout(40);
    }
    await page.mouse.up();
    relit = await settled(first.id);
    const sent = posts.length - before;
    assert.ok(sent >= 1 && sent < 12, `throttled: ${sent} renders for 12 moves`);
    const scale = Number(await slider.inputValue());
    assert.ok(scale > 1.5, `slider at ${scale}`);
    const name = await slider.getAttribute('data-light');
    const lights = posts.at(-1).body.lights[name];
    assert.ok(lights.every((c) => c > 0), JSON.stringify(lights));
    assert.equal(relit.stats.cache, 'hit', 're-lit from the cached hierarchy');
    assert.equal(relit.stats.timings_s.refine, 0);
    assert.notDeepEqual(relit.png, first.png, 'the image changed');
  });

  let orbited;
  await step('orbit', async () => {
    await page.locator('#image').scrollIntoViewIfNeeded();
    const box = await page.locator('#image').boundingBox();
    const [x, y] = [box.x + box.width / 2, box.y + box.height / 2];
    await page.mouse.move(x, y);
    await page.mouse.down();
    for (let i = 1; i <= 6; i += 1) await page.mouse.move(x + 10 * i, y + 3 * i);
    await page.mouse.up();
    orbited = await settled(relit.id);
    const cam = posts.at(-1).body.camera;
    assert.ok(cam && cam.position.length === 3 && cam.target.length === 3, JSON.stringify(cam));
    assert.equal(orbited.stats.cache, 'hit', 're-viewed from the cached hierarchy');
    assert.notDeepEqual(orbited.png, relit.png, 'the view changed');
  });

  await step('mesh-overlay', async () => {
    const [current, pinned] = await page.$$eval('figure img', (imgs) => imgs.map((i) => i.src));
    assert.ok(pinned.includes(`/${first.id}/`) && current.includes(`/${orbited.id}/`), 'the pinned render stays');
    await page.check('#mesh');
    await page.waitForFunction(() => {
      const i = document.getElementById('image');
      return i.src.endsWith('/mesh.png') && i.complete && i.naturalWidth === 128;
    });
  });

  await step('download', async () => {
    await page.uncheck('#mesh');
    await page.waitForFunction(() => document.getElementById('image').src.endsWith('/image.png'));
    for (const [link, magic] of [['#dl-png', '89504e470d0a1a0a'], ['#dl-exr', '762f3101']]) {
      const [download] = await Promise.all([page.waitForEvent('download'), page.click(link)]);
      const file = join(ARTEFACTS, download.suggestedFilename());
      await download.saveAs(file);
      const bytes = readFileSync(file);
      assert.equal(bytes.subarray(0, magic.length / 2).toString('hex'), magic, `${link} signature`);
      if (link === '#dl-png') assert.deepEqual(bytes, orbited.png);
    }
    const [download] = await Promise.all([page.waitForEvent('download'), page.click('#dl-stats')]);
    const stats = JSON.parse(readFileSync(await download.path(), 'utf8'));
    assert.equal(stats.id, orbited.id);
    assert.equal(stats.stats.cache, 'hit');
  });

  let lit;
  await step('sky-and-exposure', async () => {
    await page.check('#sky-on');
    const skied = await settled(orbited.id);
    const sky = posts.at(-1).body.sky;
    assert.ok(Array.isArray(sky) && sky.length === 3 && sky.every((c) => c > 0), JSON.stringify(sky));
    assert.notDeepEqual(skied.png, orbited.png, 'the sky lit the image');
    const exposure = page.locator('#exposure');
    await exposure.fill('2');
    await exposure.dispatchEvent('change');
    lit = await settled(skied.id);
    assert.equal(posts.at(-1).body.exposure, 2);
    assert.equal(lit.stats.cache, 'hit', 'exposure re-renders from the cache');
    assert.notDeepEqual(lit.png, skied.png, 'the exposure changed the PNG');
    // Back to the scene's own light, so the latency below is measured as before.
    await page.uncheck('#sky-on');
    lit = await settled(lit.id);
    await exposure.fill('0');
    await exposure.dispatchEvent('change');
    lit = await settled(lit.id);
    assert.equal(posts.at(-1).body.sky, undefined);
    assert.equal(posts.at(-1).body.exposure, undefined);
  });

  await step('seed', async () => {
    await page.fill('#seed', '7');
    await page.click('#render');
    lit = await settled(lit.id);
    assert.equal(posts.at(-1).body.solver.seed, 7);
    await page.fill('#seed', '');
  });

  await step('cancel', async () => {
    await page.selectOption('#quality', 'high');
    await page.fill('#width', '512');
    await page.fill('#height', '512');
    await page.click('#render');
    await page.waitForSelector('#cancel:not([disabled])');
    await page.click('#cancel');
    await page.waitForFunction(() => document.getElementById('status').textContent === 'cancelled');
    const id = posts.at(-1).id;
    const headers = KEY ? { authorization: `Basic ${Buffer.from(`viewer:${KEY}`).toString('base64')}` } : {};
    const status = await (await page.request.get(new URL(`/v1/renders/${id}`, base).href, { headers })).json();
    assert.equal(status.status, 'cancelled', JSON.stringify(status));
    assert.equal(await page.isDisabled('#cancel'), true, 'nothing left to cancel');
    await page.selectOption('#quality', 'draft');
    await page.fill('#width', '128');
    await page.fill('#height', '128');
  });

  await step('drop', async () => {
    // What a drop from the desktop delivers: a DataTransfer holding the file.
    await page.evaluate(([name, text]) => {
      const data = new DataTransfer();
      data.items.add(new File([text], name, { type: 'model/gltf+json' }));
      document.getElementById('drop').dispatchEvent(new DragEvent('drop', { dataTransfer: data, bubbles: true, cancelable: true }));
    }, ['dropped.gltf', readFileSync(SCENE, 'utf8')]);
    await page.waitForFunction(() => /^uploaded dropped\.gltf as scene-/.test(document.getElementById('status').textContent));
    const dropped = await page.inputValue('#scene');
    assert.equal(dropped, scene, 'the same bytes dropped are the scene uploaded before');
  });

  await step('delete-scene', async () => {
    assert.equal(await page.isDisabled('#delete-scene'), false, 'an upload can be deleted');
    await page.click('#delete-scene');
    await page.waitForFunction((id) => ![...document.querySelectorAll('#scene option')].some((o) => o.value === id), scene);
    await page.selectOption('#scene', 'cornell');
    await page.waitForFunction(() => document.getElementById('delete-scene').disabled);
  });

  await step('error', async () => {
    await page.setInputFiles('#file', { name: 'broken.gltf', mimeType: 'model/gltf+json', buffer: Buffer.from('{"asset": {}}') });
    await page.waitForSelector('#error:not([hidden])');
    assert.match(await page.textContent('#error'), /^broken\.gltf: glTF import failed/);
  });

  // The issue's latency: the Cornell box at 256x256, a slider released, the re-lit image on
  // screen (from the cached hierarchy). Measured in the page, from the slider's change event to
  // the load of the image of the last render it submitted; reported, not asserted (a shared
  // machine's timing is no test), in latency.json.
  if (!KEY) {
    await step('relight-latency', async () => {
      await page.selectOption('#scene', 'cornell');
      await page.waitForFunction(() => document.querySelectorAll('#lights input[type=range]').length > 0
        && document.getElementById('scene-info').textContent.length > 0);
      await page.selectOption('#quality', 'normal');
      await page.fill('#width', '256');
      await page.fill('#height', '256');
      const before = (await shown()).id;
      await page.click('#render');
      let last = await settled(before);
      const slider = page.locator('#lights input[type=range]').first();
      await slider.evaluate((input) => {
        window.latency = { changes: [], loads: [] };
        input.addEventListener('change', () => window.latency.changes.push(performance.now()));
        const image = document.getElementById('image');
        image.addEventListener('load', () => window.latency.loads.push({ t: performance.now(), src: image.src }));
      });
      await slider.scrollIntoViewIfNeeded();
      const box = await slider.boundingBox();
      const y = box.y + box.height / 2;
      const samples = [];
      for (let k = 0; k < 5; k += 1) {
        const x0 = box.x + box.width * (0.2 + 0.1 * k);
        await page.mouse.move(x0, y);
        await page.mouse.down();
        for (let i = 1; i <= 3; i += 1) await page.mouse.move(x0 + i * 4, y);
        await page.mouse.up();
        const now = await settled(last.id);
        assert.equal(now.stats.cache, 'hit');
        assert.deepEqual(await page.$eval('#image', (i) => [i.naturalWidth, i.naturalHeight]), [256, 256]);
        const ms = await page.evaluate((id) => {
          const change = window.latency.changes.at(-1);
          const load = window.latency.loads.filter((l) => l.src.includes(`/${id}/`)).at(-1);
          return load.t - change;
        }, now.id);
        samples.push(Math.round(ms));
        last = now;
      }
      const sorted = [...samples].sort((a, b) => a - b);
      const median = sorted[Math.floor(sorted.length / 2)];
      writeFileSync(join(ARTEFACTS, 'latency.json'), JSON.stringify({ scene: 'cornell', size: 256, release_to_image_ms: samples, median_ms: median }, null, 2));
      console.log(`re-light, Cornell 256x256: release to image ${samples.join(', ')} ms (median ${median})`);
    });
  }

  // The broken upload's 400 (Chromium logs it as a failed resource too) is the one expected.
  const unexpected = problems.filter((p) => p !== '400 POST /v1/scenes' && !/status of 400/.test(p));
  assert.deepEqual(unexpected, [], 'no script errors');
  writeFileSync(join(ARTEFACTS, 'renders.json'), JSON.stringify(posts, null, 2));
  console.log(`viewer: ${shot} steps passed in ${((Date.now() - t0) / 1000).toFixed(1)} s, ${posts.length} renders submitted`);
} finally {
  await context.close();
  rmSync(profile, { recursive: true, force: true });
}
