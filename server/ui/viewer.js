// A small WebGL2 viewer for the meshes the service writes (glTF 2.0 binary: indexed
// triangles with POSITION, NORMAL, COLOR_0 under one node's transform). Written here rather
// than pulling in three.js: the dashboard must load nothing from elsewhere and keep no
// third-party code in the repository, and these files need ~300 lines, not a scene graph.
// The vertex data go to the GPU as they are in the file (no per-vertex JavaScript work), so
// a 1 M-face mesh opens in about the time its download takes; while the view moves, a large
// mesh is drawn with a subset of its triangles and in full again when the pointer is released.
"use strict";
(function () {
  const GL_TYPES = { 5120: Int8Array, 5121: Uint8Array, 5122: Int16Array, 5123: Uint16Array, 5125: Uint32Array, 5126: Float32Array };
  const SIZES = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4, MAT4: 16 };
  /** Triangles drawn while the view moves, for meshes larger than this. */
  const LITE_FACES = 60000;

  /** Splits a .glb into its JSON and binary chunks. */
  function parseGlb(buffer) {
    const view = new DataView(buffer);
    if (buffer.byteLength < 20 || view.getUint32(0, true) !== 0x46546c67) throw new Error("not a glTF binary (.glb)");
    if (view.getUint32(4, true) !== 2) throw new Error("glTF version " + view.getUint32(4, true) + " (2 expected)");
    let at = 12, json = null, bin = null;
    while (at + 8 <= buffer.byteLength) {
      const length = view.getUint32(at, true), kind = view.getUint32(at + 4, true);
      const body = new Uint8Array(buffer, at + 8, length);
      if (kind === 0x4e4f534a) json = JSON.parse(new TextDecoder().decode(body));
      else if (kind === 0x004e4942) bin = body;
      at += 8 + length;
    }
    if (!json) throw new Error("the .glb has no JSON chunk");
    return { json, bin };
  }

  /** An accessor's data as a typed array over the binary chunk, with its layout. */
  function accessor(gltf, bin, index) {
    const a = gltf.accessors[index];
    const bv = gltf.bufferViews[a.bufferView];
    const Type = GL_TYPES[a.componentType];
    const components = SIZES[a.type];
    const offset = bin.byteOffset + (bv.byteOffset || 0) + (a.byteOffset || 0);
    const stride = bv.byteStride || 0;
    const length = stride ? ((a.count - 1) * stride) / Type.BYTES_PER_ELEMENT + components : a.count * components;
    return {
      data: new Type(bin.buffer, offset, length),
      componentType: a.componentType, components, count: a.count, stride,
      normalized: !!a.normalized, min: a.min, max: a.max,
    };
  }

  // ---- 4×4 column-major matrices ------------------------------------------------------
  const M = {
    identity: () => [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1],
    mul(a, b) {
      const o = new Array(16);
      for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++) {
        let s = 0;
        for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
        o[c * 4 + r] = s;
      }
      return o;
    },
    perspective(fovy, aspect, near, far) {
      const f = 1 / Math.tan(fovy / 2), nf = 1 / (near - far);
      return [f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) * nf, -1, 0, 0, 2 * far * near * nf, 0];
    },
    lookAt(eye, at, up) {
      const z = norm(sub(eye, at)), x = norm(cross(up, z)), y = cross(z, x);
      return [x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0,
        -dot(x, eye), -dot(y, eye), -dot(z, eye), 1];
    },
    fromNode(n) {
      if (n.matrix) return n.matrix.slice();
      const [x, y, z, w] = n.rotation || [0, 0, 0, 1];
      const [sx, sy, sz] = n.scale || [1, 1, 1];
      const t = n.translation || [0, 0, 0];
      return [
        (1 - 2 * (y * y + z * z)) * sx, 2 * (x * y + z * w) * sx, 2 * (x * z - y * w) * sx, 0,
        2 * (x * y - z * w) * sy, (1 - 2 * (x * x + z * z)) * sy, 2 * (y * z + x * w) * sy, 0,
        2 * (x * z + y * w) * sz, 2 * (y * z - x * w) * sz, (1 - 2 * (x * x + y * y)) * sz, 0,
        t[0], t[1], t[2], 1,
      ];
    },
    apply(m, p) {
      return [0, 1, 2].map((r) => m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] + m[12 + r]);
    },
  };
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const norm = (a) => { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; };

  const VERTEX = `#version 300 es
in vec3 position; in vec3 normal; in vec4 color;
uniform mat4 mvp; uniform mat4 modelView;
out vec3 vNormal; out vec4 vColor;
void main() {
  vNormal = mat3(modelView) * normal;
  vColor = color;
  gl_Position = mvp * vec4(position, 1.0);
}`;
  const FRAGMENT = `#version 300 es
precision highp float;
in vec3 vNormal; in vec4 vColor;
uniform bool shading; uniform bool colours;
out vec4 outColor;
vec3 toSrgb(vec3 c) {
  return mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}
void main() {
  vec3 base = colours ? vColor.rgb : vec3(0.6);
  float light = 1.0;
  if (shading) {
    vec3 n = normalize(vNormal);
    if (!gl_FrontFacing) n = -n;
    // A head light a little above the eye, plus ambient: every visible face is lit.
    light = 0.3 + 0.7 * max(dot(n, normalize(vec3(0.3, 0.5, 1.0))), 0.0);
  }
  // COLOR_0 is linear (glTF); the canvas shows sRGB.
  outColor = vec4(toSrgb(base * light), 1.0);
}`;

  class MeshViewer {
    /** A viewer drawing into `canvas`; call load(arrayBuffer) with a .glb. */
    constructor(canvas) {
      this.canvas = canvas;
      const gl = canvas.getContext("webgl2", { antialias: true, preserveDrawingBuffer: true });
      if (!gl) throw new Error("this browser has no WebGL2");
      this.gl = gl;
      this.options = { shading: true, colours: true };
      this.program = this.compile();
      this.draws = [];
      this.stats = { faces: 0, vertices: 0 };
      this.yaw = 0.6; this.pitch = 0.35; this.distance = 3; this.target = [0, 0, 0];
      this.pending = false;
      this.moving = false;
      this.bindControls();
      this.resizeObserver = new ResizeObserver(() => this.redraw());
      this.resizeObserver.observe(canvas);
    }

    compile() {
      const gl = this.gl;
      const shader = (kind, src) => {
        const s = gl.createShader(kind);
        gl.shaderSource(s, src);
        gl.compileShader(s);
        if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
        return s;
      };
      const p = gl.createProgram();
      gl.attachShader(p, shader(gl.VERTEX_SHADER, VERTEX));
      gl.attachShader(p, shader(gl.FRAGMENT_SHADER, FRAGMENT));
      gl.bindAttribLocation(p, 0, "position");
      gl.bindAttribLocation(p, 1, "normal");
      gl.bindAttribLocation(p, 2, "color");
      gl.linkProgram(p);
      if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
      return p;
    }

    /** Loads a .glb: every triangle primitive of every node with a mesh. */
    load(buffer) {
      const gl = this.gl;
      const { json, bin } = parseGlb(buffer);
      const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
      let faces = 0, vertices = 0;
      const visit = (index, parent) => {
        const node = json.nodes[index];
        const matrix = M.mul(parent, M.fromNode(node));
        if (node.mesh !== undefined) {
          for (const prim of json.meshes[node.mesh].primitives) {
            if ((prim.mode ?? 4) !== 4 || prim.attributes.POSITION === undefined || !bin) continue;
            const vao = gl.createVertexArray();
            gl.bindVertexArray(vao);
            const attribute = (location, name, fallback) => {
              if (prim.attributes[name] === undefined || !bin) {
                gl.disableVertexAttribArray(location);
                gl.vertexAttrib4f(location, ...fallback);
                return null;
              }
              const a = accessor(json, bin, prim.attributes[name]);
              const buf = gl.createBuffer();
              gl.bindBuffer(gl.ARRAY_BUFFER, buf);
              gl.bufferData(gl.ARRAY_BUFFER, a.data, gl.STATIC_DRAW);
              gl.enableVertexAttribArray(location);
              gl.vertexAttribPointer(location, a.components, a.componentType, a.normalized, a.stride, 0);
              return a;
            };
            const pos = attribute(0, "POSITION", [0, 0, 0, 1]);
            attribute(1, "NORMAL", [0, 0, 1, 0]);
            attribute(2, "COLOR_0", [0.6, 0.6, 0.6, 1]);
            let count = pos.count, indexType = null, lite = null;
            if (prim.indices !== undefined) {
              const ix = accessor(json, bin, prim.indices);
              const buf = gl.createBuffer();
              gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, buf);
              gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, ix.data, gl.STATIC_DRAW);
              count = ix.count;
              indexType = ix.componentType;
              lite = this.liteIndices(gl, vao, ix);
            }
            gl.bindVertexArray(null);
            this.draws.push({ vao, count, indexType, matrix, lite });
            faces += Math.floor(count / 3);
            vertices += pos.count;
            // Bounds from the accessor's min/max (glTF requires them for POSITION).
            const amin = pos.min || [-1, -1, -1], amax = pos.max || [1, 1, 1];
            for (let c = 0; c < 8; c++) {
              const p = M.apply(matrix, [c & 1 ? amax[0] : amin[0], c & 2 ? amax[1] : amin[1], c & 4 ? amax[2] : amin[2]]);
              for (let k = 0; k < 3; k++) { lo[k] = Math.min(lo[k], p[k]); hi[k] = Math.max(hi[k], p[k]); }
            }
          }
        }
        for (const child of node.children || []) visit(child, matrix);
      };
      const scene = json.scenes ? json.scenes[json.scene || 0] : { nodes: (json.nodes || []).map((_, i) => i) };
      for (const n of scene.nodes || []) visit(n, M.identity());
      this.stats = { faces, vertices };
      if (faces > 0) {
        this.home = { target: [0, 1, 2].map((k) => (lo[k] + hi[k]) / 2), radius: Math.max(1e-6, Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) / 2) };
      } else {
        this.home = { target: [0, 0, 0], radius: 1 };
      }
      this.reset();
      return this.stats;
    }

    /**
     * For a large mesh, a second index list with every k-th triangle (about LITE_FACES in
     * all), drawn while the view moves so dragging stays fluid where the GPU is slow (a
     * software renderer); the full mesh is drawn again when the pointer is released.
     */
    liteIndices(gl, vao, ix) {
      const faces = Math.floor(ix.count / 3);
      if (faces <= LITE_FACES || ix.stride) return null;
      const k = Math.ceil(faces / LITE_FACES);
      const out = new ix.data.constructor(Math.floor(faces / k) * 3);
      for (let f = 0, o = 0; o < out.length; f += k, o += 3) {
        out[o] = ix.data[3 * f]; out[o + 1] = ix.data[3 * f + 1]; out[o + 2] = ix.data[3 * f + 2];
      }
      const liteVao = gl.createVertexArray();
      // Same vertex buffers: copy the attribute bindings by re-binding them on a new VAO.
      gl.bindVertexArray(vao);
      const bindings = [0, 1, 2].map((loc) => ({
        loc,
        enabled: gl.getVertexAttrib(loc, gl.VERTEX_ATTRIB_ARRAY_ENABLED),
        buffer: gl.getVertexAttrib(loc, gl.VERTEX_ATTRIB_ARRAY_BUFFER_BINDING),
        size: gl.getVertexAttrib(loc, gl.VERTEX_ATTRIB_ARRAY_SIZE),
        type: gl.getVertexAttrib(loc, gl.VERTEX_ATTRIB_ARRAY_TYPE),
        normalized: gl.getVertexAttrib(loc, gl.VERTEX_ATTRIB_ARRAY_NORMALIZED),
        stride: gl.getVertexAttrib(loc, gl.VERTEX_ATTRIB_ARRAY_STRIDE),
        value: gl.getVertexAttrib(loc, gl.CURRENT_VERTEX_ATTRIB),
      }));
      gl.bindVertexArray(liteVao);
      for (const b of bindings) {
        if (b.enabled) {
          gl.bindBuffer(gl.ARRAY_BUFFER, b.buffer);
          gl.enableVertexAttribArray(b.loc);
          gl.vertexAttribPointer(b.loc, b.size, b.type, b.normalized, b.stride, 0);
        } else {
          gl.vertexAttrib4fv(b.loc, b.value);
        }
      }
      const buf = gl.createBuffer();
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, buf);
      gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, out, gl.STATIC_DRAW);
      gl.bindVertexArray(vao);
      return { vao: liteVao, count: out.length };
    }

    reset() {
      this.target = this.home.target.slice();
      this.radius = this.home.radius;
      this.distance = this.radius * 2.6;
      this.yaw = 0.6; this.pitch = 0.35;
      this.redraw();
    }

    set(option, value) { this.options[option] = value; this.redraw(); }

    redraw() {
      if (this.pending) return;
      this.pending = true;
      requestAnimationFrame(() => { this.pending = false; this.draw(); });
    }

    eye() {
      const cp = Math.cos(this.pitch);
      return [
        this.target[0] + this.distance * cp * Math.sin(this.yaw),
        this.target[1] + this.distance * Math.sin(this.pitch),
        this.target[2] + this.distance * cp * Math.cos(this.yaw),
      ];
    }

    draw() {
      const gl = this.gl, canvas = this.canvas;
      const w = Math.max(1, Math.round(canvas.clientWidth * devicePixelRatio));
      const h = Math.max(1, Math.round(canvas.clientHeight * devicePixelRatio));
      if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
      gl.viewport(0, 0, w, h);
      gl.clearColor(0.93, 0.94, 0.96, 1);
      gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      gl.enable(gl.DEPTH_TEST);
      gl.useProgram(this.program);
      const near = Math.max(this.distance - this.radius * 1.5, this.distance * 1e-3);
      const proj = M.perspective(0.8, w / h, near, this.distance + this.radius * 1.5);
      const view = M.lookAt(this.eye(), this.target, [0, 1, 0]);
      const loc = (n) => gl.getUniformLocation(this.program, n);
      gl.uniform1i(loc("shading"), this.options.shading ? 1 : 0);
      gl.uniform1i(loc("colours"), this.options.colours ? 1 : 0);
      for (const d of this.draws) {
        const modelView = M.mul(view, d.matrix);
        gl.uniformMatrix4fv(loc("mvp"), false, M.mul(proj, modelView));
        gl.uniformMatrix4fv(loc("modelView"), false, modelView);
        if (this.moving && d.lite) {
          gl.bindVertexArray(d.lite.vao);
          gl.drawElements(gl.TRIANGLES, d.lite.count, d.indexType, 0);
          continue;
        }
        gl.bindVertexArray(d.vao);
        if (d.indexType) gl.drawElements(gl.TRIANGLES, d.count, d.indexType, 0);
        else gl.drawArrays(gl.TRIANGLES, 0, d.count);
      }
      gl.bindVertexArray(null);
      if (!canvas.dataset.drawnAt && this.draws.length) canvas.dataset.drawnAt = String(performance.now());
    }

    /** Drag: orbit; right- or shift-drag: pan; wheel: zoom; double-click: reset. */
    bindControls() {
      const c = this.canvas;
      let last = null, panning = false;
      c.addEventListener("contextmenu", (e) => e.preventDefault());
      c.addEventListener("pointerdown", (e) => {
        last = [e.clientX, e.clientY];
        panning = e.button === 2 || e.shiftKey;
        c.setPointerCapture(e.pointerId);
      });
      c.addEventListener("pointerup", () => {
        last = null;
        if (this.moving) { this.moving = false; this.redraw(); }
      });
      c.addEventListener("pointermove", (e) => {
        if (!last) return;
        this.moving = true;
        const dx = e.clientX - last[0], dy = e.clientY - last[1];
        last = [e.clientX, e.clientY];
        if (panning) {
          const eye = this.eye();
          const z = norm(sub(eye, this.target)), x = norm(cross([0, 1, 0], z)), y = cross(z, x);
          const s = (this.distance * 0.8) / c.clientHeight;
          for (let k = 0; k < 3; k++) this.target[k] += (-dx * x[k] + dy * y[k]) * s;
        } else {
          this.yaw -= dx * 0.01;
          this.pitch = Math.max(-1.55, Math.min(1.55, this.pitch + dy * 0.01));
        }
        this.redraw();
      });
      c.addEventListener("wheel", (e) => {
        e.preventDefault();
        this.distance = Math.max(this.radius * 0.05, Math.min(this.radius * 50, this.distance * Math.exp(e.deltaY * 0.001)));
        this.redraw();
      }, { passive: false });
      c.addEventListener("dblclick", () => this.reset());
    }

    dispose() {
      this.resizeObserver.disconnect();
      const ext = this.gl.getExtension("WEBGL_lose_context");
      if (ext) ext.loseContext();
    }
  }

  globalThis.ComvsViewer = { MeshViewer, parseGlb };
})();
