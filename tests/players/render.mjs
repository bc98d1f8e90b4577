// Render an exported file in headless Chromium (Debian's) and write one PNG (with alpha) per request:
//   node render.mjs SPEC.json
// SPEC: {"kind": "lottie" | "svg", "file": path, "width": px, "height": px, "out": folder,
//        "frames": [frames, fractions too] (lottie: lottie-web's own player, svg renderer)
//        "times": [seconds] (svg: the file itself, its SMIL animation paused at each time)}
import { readFileSync } from "node:fs";
import { createRequire } from "node:module";
import { join } from "node:path";
import { pathToFileURL } from "node:url";
import { chromium } from "playwright-core";

const require = createRequire(import.meta.url);
const spec = JSON.parse(readFileSync(process.argv[2], "utf8"));
const CHROMIUM = process.env.CHROMIUM || "/usr/bin/chromium";
// Without the network switches Chromium waits on its update and sync services on a closed network.
const ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
  "--disable-component-update", "--disable-sync", "--force-color-profile=srgb"];

const browser = await chromium.launch({ executablePath: CHROMIUM, headless: true, args: ARGS, timeout: 60000 });
try {
  const page = await browser.newPage({ viewport: { width: spec.width, height: spec.height }, deviceScaleFactor: 1 });
  const clip = { x: 0, y: 0, width: spec.width, height: spec.height };
  const shots = [];
  const shoot = async (name) => {
    const path = join(spec.out, name);
    await page.screenshot({ path, clip, omitBackground: true });
    shots.push(path);
  };
  if (spec.kind === "lottie") {
    await page.setContent(`<html><body style="margin:0;background:transparent">` +
      `<div id="stage" style="width:${spec.width}px;height:${spec.height}px"></div></body></html>`);
    await page.addScriptTag({ path: require.resolve("lottie-web/build/player/lottie.min.js") });
    await page.evaluate((data) => new Promise((resolve, reject) => {
      window.anim = lottie.loadAnimation({ container: document.getElementById("stage"), renderer: "svg",
        loop: true, autoplay: false, animationData: data });
      window.anim.addEventListener("DOMLoaded", resolve);
      window.anim.addEventListener("error", reject);
    }), JSON.parse(readFileSync(spec.file, "utf8")));
    for (const frame of spec.frames) {
      await page.evaluate((f) => window.anim.goToAndStop(f, true), frame);
      await shoot(`frame_${String(shots.length).padStart(4, "0")}.png`);
    }
  } else if (spec.kind === "svg") {
    await page.goto(pathToFileURL(spec.file).href);
    for (const [i, time] of spec.times.entries()) {
      await page.evaluate((t) => new Promise((resolve) => {
        const svg = document.documentElement;
        svg.pauseAnimations();
        svg.setCurrentTime(t);
        requestAnimationFrame(() => requestAnimationFrame(resolve));  // the paused time painted
      }), time);
      await shoot(`time_${String(i).padStart(4, "0")}.png`);
    }
  } else {
    throw new Error(`unknown kind ${spec.kind}`);
  }
  console.log(JSON.stringify({ shots, chromium: browser.version() }));
} finally {
  await browser.close();
}
