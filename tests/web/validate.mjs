// Validates a .glb with the Khronos glTF validator; prints its report's issue counts and messages
// as JSON. Usage: node validate.mjs MODULES_DIR FILE.glb
import { createRequire } from 'node:module';
import { readFileSync } from 'node:fs';
import { join } from 'node:path';

const [modules, file] = process.argv.slice(2);
const require = createRequire(join(modules, 'noop.js'));
const validator = require('gltf-validator');
const report = await validator.validateBytes(new Uint8Array(readFileSync(file)), {
  uri: file,
  maxIssues: 1000,
});
const messages = report.issues.messages.map((m) => ({
  code: m.code,
  severity: m.severity,
  message: m.message,
  pointer: m.pointer,
}));
console.log(JSON.stringify({
  validatorVersion: report.validatorVersion,
  numErrors: report.issues.numErrors,
  numWarnings: report.issues.numWarnings,
  numInfos: report.issues.numInfos,
  numHints: report.issues.numHints,
  messages,
}));
