// Renders a .glb the way three.js-based viewers do (GLTFLoader, the file's own materials,
// sRGB output, ambient + directional light, camera framing the bounding box from the front)
// in headless Chromium, and prints what the image holds as JSON.
// Usage: node render.mjs PACKAGES_DIR FILE.glb [VARIANT]
//   PACKAGES_DIR holds node_modules/three and node_modules/playwright-core.
//   VARIANT (controls that show the checks have teeth): "as-is" (default), "default-material"
//   (the glTF default a file without a material gets: metallic 1, roughness 1), "srgb-as-linear"
//   (the colour attribute re-encoded the way an sRGB-bytes COLOR_0 is misread).
// Output: {"width", "height", "object_pixels", "top": [r,g,b], "bottom": [r,g,b]} where top and
// bottom are the mean sRGB colours (0–255) of the object's pixels above and below the image's
// middle row, and object_pixels counts pixels that are not the (pure green) background.
import { readFileSync } from "node:fs";
import { createRequire } from "node:module";
import path from "node:path";

const [dir, file, variant = "as-is"] = process.argv.slice(2);
const { chromium } = createRequire(dir + "/")("playwright-core");
const three = path.join(dir, "node_modules/three");
const SIZE = 128;

const page_html = `<!doctype html><html><body style="margin:0">
<script type="importmap">{"imports": {"three": "/three/build/three.module.js",
  "three/addons/": "/three/examples/jsm/"}}</script>
<script type="module">
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
try {
  const renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
  renderer.setPixelRatio(1);
  renderer.setSize(${SIZE}, ${SIZE});
  document.body.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x00ff00);
  const gltf = await new GLTFLoader().loadAsync("/model.glb");
  scene.add(gltf.scene);
  const variant = ${JSON.stringify(variant)};
  gltf.scene.traverse((o) => {
    if (!o.isMesh) return;
    if (variant === "default-material") {
      o.material = new THREE.MeshStandardMaterial({ metalness: 1, roughness: 1, vertexColors: true });
    }
    if (variant === "srgb-as-linear") {
      const c = o.geometry.getAttribute("color");
      for (let i = 0; i < c.count; i++) {
        for (let k = 0; k < 3; k++) {
          const l = c.getComponent(i, k);
          c.setComponent(i, k, l <= 0.0031308 ? 12.92 * l : 1.055 * Math.pow(l, 1 / 2.4) - 0.055);
        }
      }
    }
  });
  // Lights sum to π so a front-facing Lambertian surface shows its albedo.
  scene.add(new THREE.AmbientLight(0xffffff, 0.4 * Math.PI));
  const box = new THREE.Box3().setFromObject(gltf.scene);
  const centre = box.getCenter(new THREE.Vector3());
  const radius = box.getSize(new THREE.Vector3()).length() / 2;
  const camera = new THREE.PerspectiveCamera(45, 1, radius / 100, radius * 100);
  camera.position.set(centre.x, centre.y, centre.z + radius * 2.2);
  camera.lookAt(centre);
  const sun = new THREE.DirectionalLight(0xffffff, 0.6 * Math.PI);
  sun.position.copy(camera.position);
  sun.target.position.copy(centre);
  scene.add(sun, sun.target);
  renderer.render(scene, camera);
  const gl = renderer.getContext();
  const px = new Uint8Array(${SIZE} * ${SIZE} * 4);
  gl.readPixels(0, 0, ${SIZE}, ${SIZE}, gl.RGBA, gl.UNSIGNED_BYTE, px);
  const sum = { top: [0, 0, 0, 0], bottom: [0, 0, 0, 0] };
  for (let y = 0; y < ${SIZE}; y++) {
    for (let x = 0; x < ${SIZE}; x++) {
      const i = 4 * (y * ${SIZE} + x);
      if (px[i] < 8 && px[i + 1] > 247 && px[i + 2] < 8) continue; // background
      const s = y >= ${SIZE} / 2 ? sum.top : sum.bottom; // readPixels rows run bottom-up
      for (let k = 0; k < 3; k++) s[k] += px[i + k];
      s[3] += 1;
    }
  }
  const mean = (s) => (s[3] ? s.slice(0, 3).map((v) => v / s[3]) : null);
  window.result = { width: ${SIZE}, height: ${SIZE}, object_pixels: sum.top[3] + sum.bottom[3],
    top: mean(sum.top), bottom: mean(sum.bottom) };
} catch (e) {
  window.result = { error: String(e && e.stack || e) };
}
</script></body></html>`;

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  args: [
    "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync",
  ],
});
try {
  const page = await browser.newPage();
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  // Everything is served from disk through request interception: no server, no network.
  await page.route("http://render.test/**", (route) => {
    const url = new URL(route.request().url());
    if (url.pathname === "/") return route.fulfill({ contentType: "text/html", body: page_html });
    if (url.pathname === "/model.glb")
      return route.fulfill({ contentType: "model/gltf-binary", body: readFileSync(file) });
    if (url.pathname.startsWith("/three/")) {
      const local = path.join(three, url.pathname.slice("/three/".length));
      if (!local.startsWith(three + path.sep)) return route.fulfill({ status: 404 });
      return route.fulfill({ contentType: "text/javascript", path: local });
    }
    return route.fulfill({ status: 404 });
  });
  await page.goto("http://render.test/");
  await page.waitForFunction(() => window.result !== undefined, null, { timeout: 60000 });
  const result = await page.evaluate(() => window.result);
  if (errors.length) result.page_errors = errors;
  console.log(JSON.stringify(result));
  process.exit(result.error ? 1 : 0);
} finally {
  await browser.close();
}
