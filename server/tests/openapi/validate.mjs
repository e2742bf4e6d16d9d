// Validates an OpenAPI document with @apidevtools/swagger-parser (10.1+ for OpenAPI 3.1)
// and prints its paths and methods as one JSON object on stdout:
//
//   node validate.mjs NODE_MODULES_PARENT_DIR path/to/openapi.yaml
//   → {"valid": true, "paths": {"/v1/jobs": ["get", "post"], ...}}
//   → {"valid": false, "error": "..."}  (exit status 1)
//
// NODE_MODULES_PARENT_DIR is the directory holding node_modules/@apidevtools/swagger-parser,
// e.g. the --prefix of `npm install --prefix DIR @apidevtools/swagger-parser@10`.

import { createRequire } from "node:module";
import path from "node:path";

const METHODS = ["get", "put", "post", "delete", "options", "head", "patch", "trace"];

function fail(error) {
  process.stdout.write(JSON.stringify({ valid: false, error: String(error) }) + "\n");
  process.exit(1);
}

async function main() {
  const [modulesParent, document] = process.argv.slice(2);
  if (!modulesParent || !document) {
    fail("usage: node validate.mjs NODE_MODULES_PARENT_DIR path/to/openapi.yaml");
  }
  let SwaggerParser;
  try {
    // Resolve from NODE_MODULES_PARENT_DIR, not from this script's directory.
    const require = createRequire(path.join(path.resolve(modulesParent), "noop.js"));
    const loaded = require("@apidevtools/swagger-parser");
    SwaggerParser = loaded.default ?? loaded;
  } catch (e) {
    fail(`cannot load @apidevtools/swagger-parser from ${modulesParent}: ${e.message}`);
  }
  let api;
  try {
    // Dereferences $refs and validates against the OpenAPI schema and its rules.
    api = await SwaggerParser.validate(path.resolve(document));
  } catch (e) {
    fail(e && e.message ? e.message : e);
  }
  if (typeof api.openapi !== "string" || !api.openapi.startsWith("3.1")) {
    fail(`expected an OpenAPI 3.1 document, got openapi: ${JSON.stringify(api.openapi ?? api.swagger)}`);
  }
  const paths = {};
  for (const [p, item] of Object.entries(api.paths ?? {})) {
    paths[p] = Object.keys(item ?? {})
      .filter((k) => METHODS.includes(k))
      .sort();
  }
  process.stdout.write(JSON.stringify({ valid: true, paths }) + "\n");
}

main().catch((e) => fail(e && e.stack ? e.stack : e));
