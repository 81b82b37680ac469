// Screenshots of pages by the system's headless Chromium, driven by puppeteer-core: each page is
// shot once its title says it has rendered. Prints one JSON line per shot (path and title).
// Usage: node shoot.mjs MODULES_DIR CHROMIUM WIDTH HEIGHT PROFILE_DIR URL=OUT.png ...
import { createRequire } from 'node:module';
import { join } from 'node:path';

const [modules, chromium, width, height, profile, ...shots] = process.argv.slice(2);
const require = createRequire(join(modules, 'noop.js'));
const puppeteer = require('puppeteer-core');
const browser = await puppeteer.launch({
  executablePath: chromium,
  headless: true,
  userDataDir: profile,
  args: [
    '--no-sandbox',
    '--disable-gpu',
    '--disable-background-networking',
    '--disable-component-update',
    '--disable-sync',
    '--no-first-run',
    '--use-angle=swiftshader',
    '--enable-unsafe-swiftshader',
    '--hide-scrollbars',
  ],
});
let failed = false;
try {
  for (const shot of shots) {
    const at = shot.lastIndexOf('=');
    const [url, path] = [shot.slice(0, at), shot.slice(at + 1)];
    const page = await browser.newPage();
    await page.setViewport({ width: Number(width), height: Number(height), deviceScaleFactor: 1 });
    await page.goto(url);
    await page.waitForFunction(
      () => document.title.startsWith('rendered') || document.title.startsWith('error'),
      { timeout: 120000 },
    );
    const title = await page.title();
    await page.screenshot({ path });
    console.log(JSON.stringify({ url, path, title }));
    failed ||= title.startsWith('error');
    await page.close();
  }
} finally {
  await browser.close();
}
process.exit(failed ? 1 : 0);
