// Validates a .glb with the Khronos glTF validator; prints the report and exits 1 on errors.
// Usage: node validate.mjs VALIDATOR_DIR FILE.glb
import { readFileSync } from "node:fs";
import { createRequire } from "node:module";
const [dir, file] = process.argv.slice(2);
const validator = createRequire(dir + "/")("gltf-validator");
const report = await validator.validateBytes(new Uint8Array(readFileSync(file)));
console.log(JSON.stringify({ errors: report.issues.numErrors, warnings: report.issues.numWarnings, messages: report.issues.messages }));
process.exit(report.issues.numErrors > 0 ? 1 : 0);
