// The CoMVS-GS dashboard: jobs, job detail with metrics, log and a 3D view of the mesh,
// workers, and upload. It speaks only the public API, with the client token the user signs in
// with. The token is kept in sessionStorage, not a cookie: the API authenticates with a bearer
// header (a cookie would add a CSRF surface every route would have to defend), the token dies
// with the tab, and the strict Content-Security-Policy (no inline or foreign script) is what
// keeps script that could read it out of the page. Tokens never appear in URLs.
"use strict";
(function () {
  const TOKEN_KEY = "comvs.token";
  const REASON_KEY = "comvs.signed-out-because";
  const STATES = ["uploading", "queued", "running", "succeeded", "failed", "canceled"];
  const FINAL = new Set(["succeeded", "failed", "canceled"]);
  const main = () => document.getElementById("main");
  let cleanup = [];

  // ---- DOM ------------------------------------------------------------------------------
  /** el("tag.class", {attr: value, on: {click}}, ...children): text is always textContent. */
  function el(spec, attrs, ...children) {
    const [tag, ...classes] = spec.split(".");
    const e = document.createElement(tag || "div");
    if (classes.length) e.className = classes.join(" ");
    for (const [k, v] of Object.entries(attrs || {})) {
      if (k === "on") for (const [ev, f] of Object.entries(v)) e.addEventListener(ev, f);
      else if (k === "dataset") Object.assign(e.dataset, v);
      // Through the CSSOM: the CSP allows no style attributes.
      else if (k === "style") e.style.cssText = v;
      else if (v !== undefined && v !== null && v !== false) e.setAttribute(k, v === true ? "" : v);
    }
    for (const c of children.flat()) {
      if (c === null || c === undefined || c === false) continue;
      e.append(c instanceof Node ? c : document.createTextNode(String(c)));
    }
    return e;
  }
  const show = (...nodes) => main().replaceChildren(...nodes);

  // ---- API --------------------------------------------------------------------------------
  const token = () => sessionStorage.getItem(TOKEN_KEY);

  class ApiError extends Error {
    constructor(status, body) {
      super((body && body.error && body.error.message) || `HTTP ${status}`);
      this.status = status;
      this.code = body && body.error && body.error.code;
    }
  }

  async function api(path, { method = "GET", json, text = false } = {}) {
    const headers = { Authorization: "Bearer " + token() };
    let body;
    if (json !== undefined) {
      headers["Content-Type"] = "application/json";
      body = JSON.stringify(json);
    }
    const r = await fetch(path, { method, headers, body });
    if (r.status === 401 || (r.status === 403 && !path.startsWith("/v1/jobs/"))) {
      const b = await r.json().catch(() => null);
      signOut(b && b.error ? b.error.message : "your token was refused");
      throw new ApiError(r.status, b);
    }
    if (!r.ok) throw new ApiError(r.status, await r.json().catch(() => null));
    if (r.status === 204) return null;
    return text ? r.text() : r.json();
  }

  /**
   * Server-sent events over fetch (EventSource cannot send the Authorization header).
   * Reconnects with backoff until closed, or until `end()` returns true when a stream ends.
   */
  function subscribe(path, handlers) {
    const ctrl = new AbortController();
    let closed = false;
    (async () => {
      let delay = 500;
      while (!closed) {
        try {
          const r = await fetch(path, {
            headers: { Authorization: "Bearer " + token(), Accept: "text/event-stream" },
            signal: ctrl.signal,
          });
          if (r.status === 401) { signOut("your token was refused"); return; }
          if (!r.ok) throw new Error(`HTTP ${r.status}`);
          if (handlers.open) handlers.open();
          delay = 500;
          const reader = r.body.getReader();
          const decoder = new TextDecoder();
          let buf = "";
          for (;;) {
            const { value, done } = await reader.read();
            if (done) break;
            buf += decoder.decode(value, { stream: true });
            let at;
            while ((at = buf.indexOf("\n\n")) >= 0) {
              const chunk = buf.slice(0, at);
              buf = buf.slice(at + 2);
              let event = "message", data = "";
              for (const line of chunk.split("\n")) {
                if (line.startsWith("event:")) event = line.slice(6).trim();
                else if (line.startsWith("data:")) data += (data ? "\n" : "") + line.slice(5).replace(/^ /, "");
              }
              if (data && handlers[event]) handlers[event](JSON.parse(data));
            }
          }
          if (handlers.end && handlers.end()) return;
        } catch (e) {
          if (closed) return;
        }
        await new Promise((ok) => setTimeout(ok, delay));
        delay = Math.min(delay * 2, 10000);
      }
    })();
    const sub = { close() { closed = true; ctrl.abort(); } };
    cleanup.push(() => sub.close());
    return sub;
  }

  // ---- formatting -------------------------------------------------------------------------
  function duration(seconds) {
    if (seconds === null || seconds === undefined || !isFinite(seconds)) return "";
    if (seconds < 1) return `${Math.round(seconds * 1000)} ms`;
    if (seconds < 60) return `${seconds.toFixed(1)} s`;
    if (seconds < 3600) return `${Math.floor(seconds / 60)} min ${Math.round(seconds % 60)} s`;
    if (seconds < 86400) return `${Math.floor(seconds / 3600)} h ${Math.round((seconds % 3600) / 60)} min`;
    return `${Math.floor(seconds / 86400)} d ${Math.round((seconds % 86400) / 3600)} h`;
  }
  const since = (iso) => (iso ? (Date.now() - Date.parse(iso)) / 1000 : null);
  const between = (a, b) => (a ? ((b ? Date.parse(b) : Date.now()) - Date.parse(a)) / 1000 : null);
  function bytes(n) {
    if (n < 1e3) return `${n} B`;
    if (n < 1e6) return `${(n / 1e3).toFixed(1)} kB`;
    if (n < 1e9) return `${(n / 1e6).toFixed(1)} MB`;
    return `${(n / 1e9).toFixed(2)} GB`;
  }
  const stateBadge = (s) => el("span.badge.state-" + s, {}, s);
  function progressBar(job) {
    const pct = Math.round((job.progress || 0) * 100);
    return el("div.progress", { role: "progressbar", "aria-valuenow": pct, "aria-valuemin": 0, "aria-valuemax": 100, title: job.message || "" },
      el("div.bar", { style: `width:${pct}%` }), el("span", {}, `${pct}%`));
  }

  // ---- sign-in ----------------------------------------------------------------------------
  function signOut(message) {
    sessionStorage.removeItem(TOKEN_KEY);
    // Kept for the tab, so the reason still shows after a reload.
    if (message) sessionStorage.setItem(REASON_KEY, message);
    for (const f of cleanup) f();
    cleanup = [];
    document.body.classList.remove("signed-in");
    signIn(message);
  }

  function signIn(message) {
    const input = el("input", { type: "password", id: "token", autocomplete: "off", placeholder: "comvs_…", required: true });
    const error = el("p.error", { id: "signin-error", role: "alert" }, message || sessionStorage.getItem(REASON_KEY) || "");
    const form = el("form.card.signin", {
      on: {
        submit: async (e) => {
          e.preventDefault();
          const t = input.value.trim();
          // A worker token answers 403 on client routes: it cannot sign in here.
          const r = await fetch("/v1/jobs?limit=1", { headers: { Authorization: "Bearer " + t } });
          if (r.ok) {
            sessionStorage.setItem(TOKEN_KEY, t);
            sessionStorage.removeItem(REASON_KEY);
            location.hash = "#/jobs";
            route();
            return;
          }
          const body = await r.json().catch(() => null);
          error.textContent = r.status === 403
            ? "That is a worker token: sign in with a client token."
            : (body && body.error && body.error.message) || `refused (HTTP ${r.status})`;
        },
      },
    },
    el("h1", {}, "Sign in"),
    el("label", { for: "token" }, "Client token"),
    input,
    el("button", { type: "submit", id: "signin" }, "Sign in"),
    error,
    el("p.hint", {}, "Create one with `comvs-server token create --scope client`. It is kept only for this browser tab."));
    document.body.classList.remove("signed-in");
    show(form);
    input.focus();
  }

  // ---- jobs -------------------------------------------------------------------------------
  async function jobAction(job, action) {
    const verbs = { cancel: "Cancel", retry: "Retry", delete: "Delete" };
    if (!confirm(`${verbs[action]} job ${job.name || job.id}?${action === "delete" ? " Its files are removed." : ""}`)) return;
    try {
      if (action === "delete") await api(`/v1/jobs/${job.id}`, { method: "DELETE" });
      else await api(`/v1/jobs/${job.id}/${action}`, { method: "POST", json: {} });
    } catch (e) {
      alert(e.message);
    }
  }

  function actionButtons(job) {
    const b = (action, label) => el("button.small", { type: "button", dataset: { action }, on: { click: () => jobAction(job, action) } }, label);
    return el("span.actions", {},
      !FINAL.has(job.state) && b("cancel", "Cancel"),
      (job.state === "failed" || job.state === "canceled") && b("retry", "Retry"),
      b("delete", "Delete"));
  }

  function jobRow(job) {
    const age = since(job.created_at);
    const ran = between(job.started_at, job.finished_at);
    return el("tr", { dataset: { job: job.id, state: job.state } },
      el("td", {}, el("a", { href: `#/job/${job.id}` }, job.name || job.id.slice(0, 12)), el("div.sub", {}, job.id)),
      el("td", {}, stateBadge(job.state)),
      el("td", {}, job.stage || ""),
      el("td", {}, progressBar(job), el("div.sub", {}, job.message || "")),
      el("td.num", {}, job.queue_position ?? ""),
      el("td.num", {}, `${job.attempt}/${job.max_attempts}`),
      el("td.num", { title: job.created_at }, duration(age)),
      el("td.num", {}, duration(ran)),
      el("td", {}, actionButtons(job)));
  }

  async function jobsPage(params) {
    const state = params.get("state") || "";
    const cursor = params.get("cursor") || "";
    const started = performance.now();
    const query = new URLSearchParams({ limit: "50" });
    if (state) query.set("state", state);
    if (cursor) query.set("cursor", cursor);
    const list = await api(`/v1/jobs?${query}`);
    const shown = new Map(list.jobs.map((j) => [j.id, j]));
    const tbody = el("tbody", {}, list.jobs.map(jobRow));
    const filter = el("select", {
      id: "state-filter",
      on: { change: (e) => { location.hash = "#/jobs" + (e.target.value ? `?state=${e.target.value}` : ""); } },
    }, el("option", { value: "" }, "all states"), STATES.map((s) => el("option", { value: s, selected: s === state }, s)));
    const empty = el("p.empty", {}, list.jobs.length ? "" : "No jobs" + (state ? ` ${state}` : "") + ".");
    const pager = el("div.pager", {},
      cursor && el("a", { href: "#/jobs" + (state ? `?state=${state}` : "") }, "« newest"),
      list.next_cursor && el("a", { href: `#/jobs?${new URLSearchParams({ ...(state ? { state } : {}), cursor: list.next_cursor })}`, id: "next-page" }, "older »"));
    show(el("section", {},
      el("div.toolbar", {}, el("h1", {}, "Jobs"), el("label", {}, "State ", filter), el("span.live", { id: "live" }, "")),
      el("table.jobs", { id: "jobs" },
        el("thead", {}, el("tr", {}, ["Job", "State", "Stage", "Progress", "Queue", "Attempt", "Age", "Duration", ""].map((h) => el("th", {}, h)))),
        tbody),
      empty, pager));
    document.body.dataset.jobsPaintMs = String(performance.now() - started);
    // One stream for every job: rows change in place; new jobs appear on the first page.
    const live = document.getElementById("live");
    subscribe("/v1/events", {
      open: () => { live.textContent = "● live"; },
      job: (job) => {
        const old = tbody.querySelector(`tr[data-job="${job.id}"]`);
        const fits = !state || job.state === state;
        if (fits) shown.set(job.id, job); else shown.delete(job.id);
        if (old && fits) old.replaceWith(jobRow(job));
        else if (old) old.remove();
        else if (fits && !cursor) { tbody.prepend(jobRow(job)); empty.textContent = ""; }
      },
      deleted: ({ id }) => {
        shown.delete(id);
        const old = tbody.querySelector(`tr[data-job="${id}"]`);
        if (old) old.remove();
      },
      resync: () => route(),
    });
    // Ages and running durations tick without a request.
    const tick = setInterval(() => {
      for (const row of Array.from(tbody.rows)) {
        const job = shown.get(row.dataset.job);
        if (job) row.replaceWith(jobRow(job));
      }
    }, 10000);
    cleanup.push(() => clearInterval(tick));
  }

  // ---- job detail -------------------------------------------------------------------------
  /** Scalars of a metrics object as rows; nested objects become their own tables. */
  function metricsTables(metrics) {
    const tables = [];
    const walk = (obj, title) => {
      const rows = [], nested = [];
      for (const [k, v] of Object.entries(obj)) {
        if (v === null || v === undefined) continue;
        if (Array.isArray(v)) {
          rows.push([k, v.length && typeof v[0] === "object" ? `${v.length} entries` : v.join(", ")]);
        } else if (typeof v === "object") {
          nested.push([k, v]);
        } else {
          const shown = typeof v === "number"
            ? (k.endsWith("_s") ? duration(v) : k.endsWith("_bytes") ? bytes(v) : Number.isInteger(v) ? v.toLocaleString("en") : v.toPrecision(4))
            : String(v);
          rows.push([k, shown]);
        }
      }
      // A level's own values first (the top level: the counts), then its parts.
      if (rows.length) {
        tables.push(el("table.kv", {}, el("caption", {}, title || "counts"),
          el("tbody", {}, rows.map(([k, v]) => el("tr", {}, el("th", {}, k), el("td", {}, v))))));
      }
      for (const [k, v] of nested) walk(v, title ? `${title}.${k}` : k);
    };
    walk(metrics, "");
    return tables;
  }

  /** Stage durations from the metrics (each stage reports its own total). */
  function timeline(job) {
    const m = job.metrics || {};
    const stages = [];
    for (const s of ["mvs", "train", "fuse"]) {
      const t = m[s] && m[s].timings && m[s].timings.total_s;
      if (t !== undefined) stages.push([s, t]);
    }
    if (m.timings && m.timings.total_s !== undefined) stages.push(["mesh", m.timings.total_s]);
    const total = stages.reduce((a, [, t]) => a + t, 0);
    const events = [["created", job.created_at], ["started", job.started_at], ["finished", job.finished_at]].filter(([, t]) => t);
    return el("div.timeline", { id: "timeline" },
      el("ol.events", {}, events.map(([what, t]) => el("li", {}, el("b", {}, what), " ", new Date(t).toLocaleString()))),
      stages.length
        ? el("div.stages", {}, stages.map(([s, t]) => el("div.stage", { style: `flex-grow:${Math.max(t / (total || 1), 0.02)}`, title: `${s}: ${duration(t)}` }, el("span", {}, s), el("span.sub", {}, duration(t)))))
        : el("p.sub", {}, job.stage ? `now: ${job.stage} — ${job.message || ""}` : "no stage has finished yet"));
  }

  function errorBox(job) {
    if (!job.error) return null;
    return el("div.card.failure", { id: "error", role: "alert" },
      el("h2", {}, job.state === "failed" ? "The job failed" : "Last error"),
      el("p", {}, job.error.message),
      el("p.sub", {}, `code: ${job.error.code}` + (job.attempt < job.max_attempts && job.state !== "failed" ? " — it will be retried" : "")),
      (job.error.problems || []).length ? el("ul", {}, job.error.problems.map((p) => el("li", {}, el("code", {}, p.file), ": ", p.message))) : null);
  }

  async function jobPage(id) {
    let job = await api(`/v1/jobs/${id}`);
    const head = el("div");
    const body = el("div");
    const logBox = el("pre.log", { id: "log" });
    const viewerBox = el("div.viewer", { id: "viewer" });
    let viewerLoaded = false;

    const render = () => {
      head.replaceChildren(
        el("div.toolbar", {}, el("h1", {}, job.name || job.id), stateBadge(job.state), actionButtons(job)),
        el("p.sub", {}, job.id),
        progressBar(job),
        el("p", { id: "status" }, [job.stage, job.message].filter(Boolean).join(" — ")));
      const options = Object.entries(job.options || {});
      body.replaceChildren(
        errorBox(job) || "",
        el("h2", {}, "Timeline"), timeline(job),
        el("h2", {}, "Options"),
        options.length
          ? el("table.kv", {}, el("tbody", {}, options.map(([k, v]) => el("tr", {}, el("th", {}, k), el("td", {}, typeof v === "object" ? JSON.stringify(v) : String(v))))))
          : el("p.sub", {}, "defaults"),
        el("h2", {}, "Upload"),
        el("p", {}, `${job.upload.files_complete}/${job.upload.files} files, ${bytes(job.upload.bytes_received)} of ${bytes(job.upload.bytes)}`),
        el("h2", {}, "Outputs"),
        job.outputs.length
          ? el("ul.outputs", { id: "outputs" }, job.outputs.map((o) => el("li", {},
            el("a", { href: "#", dataset: { path: o.path }, on: { click: (e) => { e.preventDefault(); download(o); } } }, o.path), " ", el("span.sub", {}, bytes(o.size)))))
          : el("p.sub", {}, "none yet"),
        job.metrics ? el("div", {}, el("h2", {}, "Metrics"), el("div.metrics", { id: "metrics" }, metricsTables(job.metrics))) : "");
      if (!viewerLoaded && job.outputs.some((o) => o.path === "mesh.glb")) {
        viewerLoaded = true;
        loadViewer(job, viewerBox);
      }
    };
    const refreshLog = async () => {
      try {
        logBox.textContent = await api(`/v1/jobs/${id}/log`, { text: true });
        logBox.scrollTop = logBox.scrollHeight;
      } catch (_) { /* deleted */ }
    };
    show(el("section.detail", {}, head, el("div.columns", {}, el("div", {}, body), el("div", {}, viewerBox, el("h2", {}, "Log"), logBox))));
    render();
    refreshLog();
    if (!FINAL.has(job.state)) {
      subscribe(`/v1/jobs/${id}/events`, {
        job: (j) => { job = j; render(); refreshLog(); },
        end: () => FINAL.has(job.state),
      });
    }
  }

  /** Downloads an artifact with the token (a plain link could not send it). */
  async function download(output) {
    const r = await fetch(output.url, { headers: { Authorization: "Bearer " + token() } });
    if (!r.ok) { alert(`download failed: HTTP ${r.status}`); return; }
    const url = URL.createObjectURL(await r.blob());
    const a = el("a", { href: url, download: output.path.split("/").pop() });
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 60000);
  }

  async function loadViewer(job, box) {
    const glb = job.outputs.find((o) => o.path === "mesh.glb");
    const canvas = el("canvas", { id: "mesh-canvas", "aria-label": "3D view of mesh.glb" });
    const stats = el("span.sub", { id: "mesh-stats" }, "loading mesh.glb …");
    const toggle = (option, label) => el("label", {}, el("input", {
      type: "checkbox", checked: true, on: { change: (e) => viewer && viewer.set(option, e.target.checked) },
    }), " ", label);
    let viewer = null;
    box.replaceChildren(el("div.viewer-bar", {}, stats, toggle("shading", "shading"), toggle("colours", "vertex colours"),
      el("button.small", { type: "button", on: { click: () => viewer && viewer.reset() } }, "reset view")), canvas,
    el("p.sub", {}, "drag: orbit · right- or shift-drag: pan · wheel: zoom · double-click: reset"));
    try {
      const r = await fetch(glb.url, { headers: { Authorization: "Bearer " + token() } });
      if (!r.ok) throw new Error(`HTTP ${r.status}`);
      viewer = new ComvsViewer.MeshViewer(canvas);
      cleanup.push(() => viewer.dispose());
      const s = viewer.load(await r.arrayBuffer());
      stats.textContent = `${s.faces.toLocaleString("en")} faces, ${s.vertices.toLocaleString("en")} vertices`;
      stats.dataset.faces = String(s.faces);
    } catch (e) {
      stats.textContent = `cannot show mesh.glb: ${e.message}`;
    }
  }

  // ---- workers ------------------------------------------------------------------------------
  async function workersPage() {
    const draw = async () => {
      const { workers } = await api("/v1/workers");
      return el("table.jobs", { id: "workers" },
        el("thead", {}, el("tr", {}, ["Worker", "Adapter", "Version", "Job", "Stage", "Last seen", "Registered"].map((h) => el("th", {}, h)))),
        el("tbody", {}, workers.map((w) => el("tr", {},
          el("td", {}, w.name, el("div.sub", {}, w.id)),
          el("td", {}, w.gpu || ""),
          el("td", {}, w.version || ""),
          el("td", {}, w.job_id ? el("a", { href: `#/job/${w.job_id}` }, w.job_id.slice(0, 12)) : "idle"),
          el("td", {}, w.stage || ""),
          el("td.num", { title: w.last_seen_at }, `${duration(since(w.last_seen_at))} ago`),
          el("td.num", { title: w.registered_at }, `${duration(since(w.registered_at))} ago`)))));
    };
    const box = el("div", {}, await draw());
    show(el("section", {}, el("h1", {}, "Workers"), box));
    // Workers have no event stream of their own: job changes (leases, heartbeats) redraw.
    let pending = null;
    subscribe("/v1/events", {
      job: () => {
        if (pending) return;
        pending = setTimeout(async () => { pending = null; box.replaceChildren(await draw()); }, 1000);
      },
    });
  }

  // ---- upload -------------------------------------------------------------------------------
  function uploadPage() {
    let files = [];
    const listing = el("p.sub", { id: "picked" }, "no folder picked");
    const picker = el("input", {
      type: "file", id: "folder", webkitdirectory: true, multiple: true,
      on: { change: (e) => setFiles(ComvsUpload.fromFileList(e.target.files)) },
    });
    const drop = el("div.drop", {
      id: "drop",
      on: {
        dragover: (e) => { e.preventDefault(); drop.classList.add("over"); },
        dragleave: () => drop.classList.remove("over"),
        drop: async (e) => { e.preventDefault(); drop.classList.remove("over"); setFiles(await ComvsUpload.fromDrop(e.dataTransfer.items)); },
      },
    }, "Drop a capture folder here (images/ with sparse/0/ or transforms.json), or ", el("label.button", { for: "folder" }, "pick one"), picker);
    const setFiles = (f) => {
      files = f;
      const size = f.reduce((s, x) => s + x.file.size, 0);
      listing.textContent = f.length ? `${f.length} files, ${bytes(size)}` : "no capture files in that folder";
    };
    const name = el("input", { id: "job-name", placeholder: "optional" });
    const preset = el("select", { id: "preset" }, ["", "quick", "fast", "paper"].map((p) => el("option", { value: p }, p || "server default")));
    const method = el("select", { id: "method" }, ["", "full", "mvs-only"].map((p) => el("option", { value: p }, p || "server default")));
    const maxSize = el("input", { id: "max-size", type: "number", min: 16, step: 1, placeholder: "default" });
    const status = el("div", { id: "upload-status", role: "status" });
    const button = el("button", { type: "submit", id: "start-upload" }, "Upload and start");
    const form = el("form.card", {
      on: {
        submit: async (e) => {
          e.preventDefault();
          const options = {};
          if (preset.value) options.preset = preset.value;
          if (method.value) options.method = method.value;
          if (maxSize.value) options.max_size = Number(maxSize.value);
          button.disabled = true;
          const bar = el("div.progress", {}, el("div.bar", { style: "width:0%" }), el("span", {}, ""));
          status.replaceChildren(bar);
          try {
            const job = await ComvsUpload.upload(files, options, name.value.trim(), token(), (stage, f, what) => {
              bar.firstChild.style.width = `${Math.round(f * 100)}%`;
              bar.lastChild.textContent = `${stage} ${Math.round(f * 100)}% ${what}`;
            });
            location.hash = `#/job/${job.id}`;
          } catch (err) {
            status.replaceChildren(el("div.card.failure", { role: "alert", id: "upload-error" },
              el("p", {}, err.message),
              err.problems && err.problems.length ? el("ul", {}, err.problems.map((p) => el("li", {}, el("code", {}, p.file), ": ", p.message))) : null));
          } finally {
            button.disabled = false;
          }
        },
      },
    },
    el("h1", {}, "Upload a capture"), drop, listing,
    el("div.fields", {},
      el("label", {}, "Name ", name), el("label", {}, "Preset ", preset),
      el("label", {}, "Method ", method), el("label", {}, "Max image size (px) ", maxSize)),
    button, status,
    el("p.hint", {}, "Files go up in 8 MiB pieces; uploading the same folder with the same options again resumes the same job."));
    show(form);
  }

  // ---- routing ------------------------------------------------------------------------------
  async function route() {
    for (const f of cleanup) f();
    cleanup = [];
    if (!token()) { signIn(); return; }
    document.body.classList.add("signed-in");
    const [path, query] = location.hash.replace(/^#/, "").split("?");
    const params = new URLSearchParams(query || "");
    const parts = path.split("/").filter(Boolean);
    for (const a of document.querySelectorAll("#nav a")) a.classList.toggle("active", a.getAttribute("href") === `#/${parts[0] || "jobs"}`);
    try {
      if (parts[0] === "job" && parts[1]) await jobPage(parts[1]);
      else if (parts[0] === "workers") await workersPage();
      else if (parts[0] === "upload") uploadPage();
      else await jobsPage(params);
    } catch (e) {
      if (e.status !== 401) show(el("div.card.failure", { role: "alert" }, el("p", {}, e.message)));
    }
  }

  window.addEventListener("hashchange", route);
  document.addEventListener("DOMContentLoaded", () => {
    document.getElementById("signout").addEventListener("click", () => signOut("signed out"));
    route();
  });
})();
