// Runs a jsPsych page written by `talkinghead experiment --export jspsych` in the system's
// headless Chromium (puppeteer-core): starts it with the space bar as a participant would,
// screenshots the first trial's video twice while it plays (early, then later), answers each
// trial with the next key given, and waits for the results CSV the page saves. Prints one JSON
// line: the video's box on the page, the playback times of the two shots, the files saved.
// Usage: node jspsych.mjs MODULES CHROMIUM URL OUT_DIR PROFILE_DIR KEY[,KEY...] [T_A,T_B]
// (T_A, T_B: the playback times in seconds of the two shots, default 0.2,1.0)
import { createRequire } from 'node:module';
import { existsSync, readdirSync } from 'node:fs';
import { join } from 'node:path';

const [modules, chromium, url, out, profile, keyList, shotTimes] = process.argv.slice(2);
const [ta, tb] = (shotTimes || '0.2,1.0').split(',').map(Number);
const keys = keyList.split(',');
const require = createRequire(join(modules, 'noop.js'));
const puppeteer = require('puppeteer-core');
const browser = await puppeteer.launch({
  executablePath: chromium,
  headless: true,
  userDataDir: profile,
  args: ['--no-sandbox', '--disable-gpu', '--disable-background-networking',
         '--disable-component-update', '--disable-sync', '--no-first-run', '--hide-scrollbars'],
});
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const titled = (page, t) => page.waitForFunction(
  (t) => document.title === t || document.title === 'error', { timeout: 120000 }, t);
try {
  const page = await browser.newPage();
  await page.setViewport({ width: 800, height: 600, deviceScaleFactor: 1 });
  const cdp = await page.createCDPSession();
  await cdp.send('Browser.setDownloadBehavior', { behavior: 'allow', downloadPath: out });
  await page.goto(url);
  await titled(page, 'ready');
  if ((await page.title()) === 'error') {
    throw new Error('the page says: ' + (await page.evaluate(() => document.body.innerText)));
  }
  await page.keyboard.press('Space');
  await titled(page, 'trial 1');
  const video = 'video';
  const playing = (t) => page.waitForFunction(
    (t) => { const v = document.querySelector('video'); return v && !v.paused && v.currentTime >= t; },
    { timeout: 60000, polling: 10 }, t);
  const box = await page.evaluate(() => {
    const r = document.querySelector('video').getBoundingClientRect();
    return { x: r.x, y: r.y, width: r.width, height: r.height };
  });
  const times = [];
  for (const [at, name] of [[ta, 'shot_a.png'], [tb, 'shot_b.png']]) {
    await playing(at);
    times.push(await page.evaluate(() => document.querySelector('video').currentTime));
    await page.screenshot({ path: join(out, name), clip: box });
  }
  for (let k = 0; k < keys.length; k++) {
    await page.keyboard.press(keys[k]);
    await titled(page, k + 1 < keys.length ? 'trial ' + (k + 2) : 'finished');
    if (k + 1 < keys.length) await sleep(100);
  }
  // The browser writes the download a moment after the page asks for it.
  let files = [];
  for (let i = 0; i < 200 && !files.some((f) => f.endsWith('.csv')); i++) {
    await sleep(100);
    files = existsSync(out) ? readdirSync(out).filter((f) => f.startsWith('results_')) : [];
  }
  console.log(JSON.stringify({ box, times, files, video }));
} finally {
  await browser.close();
}
