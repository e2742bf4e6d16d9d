// Drives the dashboard in headless Chromium (playwright-core) against a live server and
// worker, as a user would, and prints what it saw as JSON (tests/dashboard.rs checks it).
// Usage: node dashboard.mjs PACKAGES_DIR URL CLIENT_TOKEN WORKER_TOKEN CAPTURE_DIR OUT_DIR BIG_GLB
//        BAD_CAPTURE_DIR
import { createRequire } from "node:module";
import path from "node:path";

const [dir, url, clientToken, workerToken, capture, out, bigGlb, badCapture] = process.argv.slice(2);
const { chromium } = createRequire(dir + "/")("playwright-core");
const result = { steps: [] };
const step = (name, extra = {}) => result.steps.push({ name, at_ms: Date.now() - t0, ...extra });
const t0 = Date.now();

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync"],
});
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 860 } });
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  // Script errors; refused requests (the sign-in attempts) are the test's own doing.
  page.on("console", (m) => {
    if (m.type() === "error" && !m.text().startsWith("Failed to load resource")) errors.push(m.text());
  });
  page.on("dialog", (d) => d.accept());
  const requests = [];
  page.on("request", (r) => requests.push(r.url()));

  // Sign-in: a worker token and an unknown one are refused with a message; the client token
  // lands on the jobs page.
  await page.goto(url + "/");
  await page.waitForSelector("#token");
  const csp = (await page.request.get(url + "/")).headers()["content-security-policy"];
  result.csp = csp;
  for (const [token, key] of [[workerToken, "worker_token_error"], ["not-a-token", "unknown_token_error"]]) {
    await page.fill("#token", token);
    await page.click("#signin");
    await page.waitForFunction(() => document.getElementById("signin-error").textContent.length > 0);
    result[key] = await page.textContent("#signin-error");
    await page.evaluate(() => { document.getElementById("signin-error").textContent = ""; });
  }
  await page.fill("#token", clientToken);
  await page.click("#signin");
  await page.waitForSelector("#jobs");
  step("signed in");
  // The SHA-256 fallback (used where crypto.subtle is missing: plain HTTP off localhost)
  // agrees with the browser's own at block-edge lengths, fed in uneven pieces.
  result.sha256_fallback_mismatches = await page.evaluate(async () => {
    const bad = [];
    for (const n of [0, 1, 55, 56, 63, 64, 65, 119, 120, 1000, 100003]) {
      const data = new Uint8Array(n);
      for (let i = 0; i < n; i++) data[i] = (i * 2654435761) >>> 24;
      const want = Array.from(new Uint8Array(await crypto.subtle.digest("SHA-256", data)), (b) => b.toString(16).padStart(2, "0")).join("");
      const h = new ComvsSha256.Sha256();
      for (let at = 0; at < n; at += 37) h.update(data.subarray(at, Math.min(n, at + 37)));
      if (h.hex() !== want) bad.push(n);
    }
    return bad;
  });
  result.token_storage = await page.evaluate(() => ({ session: !!sessionStorage.getItem("comvs.token"), cookies: document.cookie }));

  // The jobs page with 1,000 jobs in the store: time to first paint of the table.
  await page.goto(url + "/#/jobs");
  await page.reload();
  await page.waitForSelector("#jobs tbody tr");
  result.jobs_first_paint_ms = await page.evaluate(() => performance.now());
  result.jobs_rows = await page.locator("#jobs tbody tr").count();
  await page.waitForSelector("#live:has-text('live')");

  // Upload the sample through the page, with small options.
  await page.click("nav a[href='#/upload']");
  await page.waitForSelector("#folder", { state: "attached" });
  await page.setInputFiles("#folder", capture);
  result.picked = await page.textContent("#picked");
  await page.selectOption("#method", "mvs-only");
  await page.fill("#max-size", "64");
  await page.fill("#job-name", "browser upload");
  await page.click("#start-upload");
  await page.waitForURL(/#\/job\//, { timeout: 120000 });
  const jobId = page.url().split("#/job/")[1];
  result.job_id = jobId;
  step("uploaded");

  // Watch it run: progress values and states as the page shows them, live.
  const seen = [];
  const deadline = Date.now() + 600000;
  let state = "";
  while (Date.now() < deadline) {
    const now = await page.evaluate(() => ({
      state: document.querySelector(".detail .badge")?.textContent,
      progress: Number(document.querySelector(".detail [role=progressbar]")?.getAttribute("aria-valuenow")),
      status: document.getElementById("status")?.textContent,
    }));
    const last = seen[seen.length - 1];
    if (!last || last.state !== now.state || last.progress !== now.progress) seen.push(now);
    state = now.state;
    if (state === "succeeded" || state === "failed" || state === "canceled") break;
    await page.waitForTimeout(100);
  }
  result.seen = seen;
  result.final_state = state;
  step("finished", { state });
  if (state === "succeeded") {
    await page.waitForSelector("#mesh-canvas[data-drawn-at]", { timeout: 30000 });
    await page.waitForSelector("#metrics");
    // Open the finished job's page afresh: the mesh must be on screen quickly.
    await page.goto("about:blank");
    await page.goto(`${url}/#/job/${jobId}`);
    await page.waitForSelector("#mesh-canvas[data-drawn-at]", { timeout: 30000 });
    result.mesh_on_screen_ms = Number(await page.getAttribute("#mesh-canvas", "data-drawn-at"));
    result.mesh_stats = await page.textContent("#mesh-stats");
    result.metrics_tables = await page.locator("#metrics table").count();
    result.outputs = await page.locator("#outputs a").allTextContents();
    result.log_lines = (await page.textContent("#log")).split("\n").filter(Boolean).length;
    result.timeline = await page.textContent("#timeline");
    // Not blank: pixels of the canvas that differ from its clear colour.
    result.canvas = await page.evaluate(() => {
      const c = document.getElementById("mesh-canvas");
      const probe = document.createElement("canvas");
      probe.width = c.width; probe.height = c.height;
      const g = probe.getContext("2d");
      g.drawImage(c, 0, 0);
      const px = g.getImageData(0, 0, c.width, c.height).data;
      let drawn = 0;
      for (let i = 0; i < px.length; i += 4) {
        if (Math.abs(px[i] - 237) + Math.abs(px[i + 1] - 240) + Math.abs(px[i + 2] - 245) > 30) drawn++;
      }
      return { width: c.width, height: c.height, drawn_fraction: drawn / (px.length / 4) };
    });
    // Orbit with the mouse: the picture changes.
    const box = await page.locator("#mesh-canvas").boundingBox();
    const before = await page.locator("#mesh-canvas").screenshot();
    await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
    await page.mouse.down();
    await page.mouse.move(box.x + box.width / 2 + 120, box.y + box.height / 2 + 30, { steps: 6 });
    await page.mouse.up();
    await page.waitForTimeout(200);
    result.orbit_changed_picture = !before.equals(await page.locator("#mesh-canvas").screenshot());
    await page.mouse.move(0, 0);
    await page.dblclick("#mesh-canvas");
    await page.waitForTimeout(200);
    await page.screenshot({ path: path.join(out, "dashboard-viewer.png"), fullPage: false });
  }

  // A capture that fails validation: the upload page shows the problem per file.
  await page.goto(`${url}/#/upload`);
  await page.waitForSelector("#folder", { state: "attached" });
  await page.setInputFiles("#folder", badCapture);
  await page.fill("#max-size", "64");
  await page.click("#start-upload");
  await page.waitForSelector("#upload-error", { timeout: 60000 });
  result.invalid_upload_error = await page.textContent("#upload-error");
  step("invalid capture refused");

  // The viewer on a 1 M-face mesh (served to the page by the test, not the server): parse
  // and upload time, first frame, and the time of a redraw while orbiting.
  await page.route(url + "/test/big.glb", (r) => r.fulfill({ path: bigGlb, contentType: "model/gltf-binary" }));
  result.large_mesh = await page.evaluate(async () => {
    const buffer = await (await fetch("/test/big.glb")).arrayBuffer();
    const canvas = document.createElement("canvas");
    canvas.style.cssText = "width:800px;height:600px;position:fixed;left:0;top:0";
    document.body.append(canvas);
    const t0 = performance.now();
    const viewer = new ComvsViewer.MeshViewer(canvas);
    const stats = viewer.load(buffer);
    const t1 = performance.now();
    viewer.draw();
    viewer.gl.finish();
    const px = new Uint8Array(4);
    viewer.gl.readPixels(0, 0, 1, 1, viewer.gl.RGBA, viewer.gl.UNSIGNED_BYTE, px);
    const t2 = performance.now();
    const frames = 5;
    for (let i = 0; i < frames; i++) {
      viewer.yaw += 0.1;
      viewer.draw();
      viewer.gl.readPixels(0, 0, 1, 1, viewer.gl.RGBA, viewer.gl.UNSIGNED_BYTE, px);
    }
    const t3 = performance.now();
    viewer.moving = true;
    for (let i = 0; i < frames; i++) {
      viewer.yaw += 0.1;
      viewer.draw();
      viewer.gl.readPixels(0, 0, 1, 1, viewer.gl.RGBA, viewer.gl.UNSIGNED_BYTE, px);
    }
    const t4 = performance.now();
    viewer.moving = false;
    viewer.draw();
    const probe = document.createElement("canvas");
    probe.width = canvas.width; probe.height = canvas.height;
    const g = probe.getContext("2d");
    g.drawImage(canvas, 0, 0);
    const data = g.getImageData(0, 0, probe.width, probe.height).data;
    let drawn = 0;
    for (let i = 0; i < data.length; i += 4) {
      if (Math.abs(data[i] - 237) + Math.abs(data[i + 1] - 240) + Math.abs(data[i + 2] - 245) > 30) drawn++;
    }
    viewer.dispose();
    canvas.remove();
    return { faces: stats.faces, vertices: stats.vertices, bytes: buffer.byteLength, load_ms: t1 - t0,
      first_frame_ms: t2 - t1, frame_ms: (t3 - t2) / frames, moving_frame_ms: (t4 - t3) / frames, drawn_fraction: drawn / (data.length / 4) };
  });

  // Cancel a second job from the jobs page (it appears there live), confirming the dialog.
  await page.goto(`${url}/#/jobs`);
  await page.waitForSelector("#live:has-text('live')");
  const second = await page.evaluate(async (t) => {
    const r = await fetch("/v1/jobs", {
      method: "POST",
      headers: { Authorization: "Bearer " + t, "Content-Type": "application/json" },
      body: JSON.stringify({ name: "second job", options: {}, files: [{ path: "images/a.png", size: 10, sha256: "0".repeat(64) }] }),
    });
    return (await r.json()).id;
  }, clientToken);
  const row = `#jobs tr[data-job="${second}"]`;
  await page.waitForSelector(row, { timeout: 10000 });
  step("second job listed live");
  await page.click(`${row} button[data-action=cancel]`);
  await page.waitForSelector(`${row}[data-state=canceled]`, { timeout: 10000 });
  result.second_canceled = true;
  step("second job canceled");
  await page.screenshot({ path: path.join(out, "dashboard-jobs.png"), fullPage: false });

  // Workers page lists the worker with its adapter.
  await page.click("nav a[href='#/workers']");
  await page.waitForSelector("#workers tbody tr");
  result.workers_text = await page.textContent("#workers tbody");

  // A token the server no longer accepts: back to sign-in, with the reason.
  await page.evaluate(() => sessionStorage.setItem("comvs.token", "revoked-token"));
  await page.goto(`${url}/#/jobs`);
  await page.reload();
  await page.waitForSelector("#token");
  result.bad_token_error = await page.textContent("#signin-error");

  result.token_in_urls = requests.some((u) => u.includes(clientToken));
  result.page_errors = errors;
} catch (e) {
  result.error = String(e && e.stack || e);
} finally {
  await browser.close();
}
console.log(JSON.stringify(result));
process.exit(result.error ? 1 : 0);
