// Uploads a capture folder from the browser through the same API as `comvs submit`: files
// declared with their SHA-256, uploaded in 8 MiB Content-Range pieces (so an interrupted
// upload resumes from the server's Upload-Offset), then committed; the server's validation
// problems come back per file.
"use strict";
(function () {
  const PIECE = 8 << 20;
  /** What a capture holds (anything else in the folder, e.g. .DS_Store, stays behind). */
  const KEEP = /^(images|masks|sparse)\/|^transforms\.json$/;

  const encodePath = (p) => p.split("/").map(encodeURIComponent).join("/");

  /** [{path, file}] from an <input webkitdirectory> FileList: paths below the picked folder. */
  function fromFileList(list) {
    const files = Array.from(list).map((f) => ({ path: f.webkitRelativePath || f.name, file: f }));
    return relativeToRoot(files);
  }

  /** [{path, file}] from a drop of one folder (DataTransfer items). */
  async function fromDrop(items) {
    const out = [];
    const walk = async (entry, prefix) => {
      if (entry.isFile) {
        const file = await new Promise((ok, fail) => entry.file(ok, fail));
        out.push({ path: prefix + entry.name, file });
      } else if (entry.isDirectory) {
        const reader = entry.createReader();
        for (;;) {
          const batch = await new Promise((ok, fail) => reader.readEntries(ok, fail));
          if (!batch.length) break;
          for (const e of batch) await walk(e, prefix + entry.name + "/");
        }
      }
    };
    for (const item of Array.from(items)) {
      const entry = item.webkitGetAsEntry && item.webkitGetAsEntry();
      if (entry) await walk(entry, "");
    }
    return relativeToRoot(out);
  }

  /** Drops the picked folder's own name when every path starts with it. */
  function relativeToRoot(files) {
    const first = files.length ? files[0].path.split("/")[0] : "";
    const shared = files.length && files.every((f) => f.path.startsWith(first + "/"));
    return files
      .map((f) => ({ path: shared ? f.path.slice(first.length + 1) : f.path, file: f.file }))
      .filter((f) => KEEP.test(f.path) && !f.path.split("/").some((c) => c.startsWith(".")))
      .sort((a, b) => (a.path < b.path ? -1 : 1));
  }

  class ApiError extends Error {
    constructor(status, body) {
      super((body && body.error && body.error.message) || "HTTP " + status);
      this.status = status;
      this.code = body && body.error && body.error.code;
      this.problems = (body && body.error && body.error.problems) || [];
    }
  }

  /**
   * Runs the whole upload. `token`: the client token; `progress(stage, fraction, text)` is
   * called as it goes. Returns the committed job; throws ApiError (with `problems` for an
   * invalid capture).
   */
  async function upload(files, options, name, token, progress) {
    const auth = { Authorization: "Bearer " + token };
    const call = async (method, path, init = {}) => {
      const r = await fetch(path, { method, ...init, headers: { ...auth, ...(init.headers || {}) } });
      if (!r.ok) {
        let body = null;
        try { body = await r.json(); } catch (_) { /* HEAD or empty */ }
        throw new ApiError(r.status, body);
      }
      return r;
    };
    if (!files.length) throw new ApiError(400, { error: { message: "the folder holds no images/, sparse/ or transforms.json" } });
    const specs = [];
    for (let i = 0; i < files.length; i++) {
      progress("hashing", i / files.length, files[i].path);
      specs.push({ path: files[i].path, size: files[i].file.size, sha256: await ComvsSha256.sha256File(files[i].file) });
    }
    // The same folder and options find the same job again (as `comvs submit` does).
    const keyInput = new TextEncoder().encode(JSON.stringify({ files: specs, options }));
    const key = "dashboard-" + (await ComvsSha256.sha256File(new Blob([keyInput]))).slice(0, 48);
    const body = JSON.stringify({ name: name || undefined, options, files: specs });
    const job = await (await call("POST", "/v1/jobs", {
      headers: { "Content-Type": "application/json", "Idempotency-Key": key }, body,
    })).json();
    const total = specs.reduce((s, f) => s + f.size, 0) || 1;
    let done = 0;
    for (let i = 0; i < files.length; i++) {
      const { path, file } = files[i];
      const url = `/v1/jobs/${job.id}/files/${encodePath(path)}`;
      const head = await call("HEAD", url);
      if (head.headers.get("Upload-Complete") === "true") { done += file.size; continue; }
      let offset = Number(head.headers.get("Upload-Offset") || 0);
      done += offset;
      if (file.size === 0) await call("PUT", url, { body: new Blob([]) });
      while (offset < file.size) {
        const end = Math.min(offset + PIECE, file.size);
        progress("uploading", done / total, path);
        await call("PUT", url, {
          headers: { "Content-Range": `bytes ${offset}-${end - 1}/${file.size}` },
          body: file.slice(offset, end),
        });
        done += end - offset;
        offset = end;
      }
    }
    progress("validating", 1, "");
    return (await call("POST", `/v1/jobs/${job.id}/commit`, { headers: { "Content-Type": "application/json" }, body: "{}" })).json();
  }

  globalThis.ComvsUpload = { fromFileList, fromDrop, upload, ApiError };
})();
