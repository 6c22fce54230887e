#!/usr/bin/env node
// Tokenises .sk files with the extension's grammar under VS Code's own TextMate engine
// (vscode-textmate + vscode-oniguruma, the Oniguruma regex engine compiled to WebAssembly),
// and prints the tokens as JSON on stdout:
//
//   {"engine": "vscode-textmate 9.x", "grammar": "<path>",
//    "files": [{"path": "<as given>", "tokens": [{"line": 0, "start": 0, "end": 3,
//                                                 "scopes": ["source.skilang", "..."]}]}]}
//
// `line` is 0-based; `start`/`end` are columns in code points (not UTF-16 units as in
// vscode-textmate), so that they compare directly with a Python engine's. Lines end at \n,
// \r\n or \r. Tokens of zero length (the engine reports one for an empty line) are dropped.
//
// Usage: node test/tokenize.js [FILE...]   (default: the repository's tasks/*.sk and
// stdlib_skills/*.sk). Exit status 1 with a one-line `error: ...` on a missing file.
"use strict";

const fs = require("fs");
const path = require("path");

const EXT = path.resolve(__dirname, "..");
const ROOT = path.resolve(EXT, "..", "..");
const GRAMMAR = path.join(EXT, "syntaxes", "skilang.tmLanguage.json");

function fail(message) {
  process.stderr.write(`error: ${message}\n`);
  process.exit(1);
}

function loadEngine() {
  try {
    return {
      vsctm: require("vscode-textmate"),
      oniguruma: require("vscode-oniguruma"),
      version: require("vscode-textmate/package.json").version,
    };
  } catch (err) {
    fail(`vscode-textmate/vscode-oniguruma are not installed (run \`npm ci\` in ${EXT}): ${err.message}`);
  }
}

function defaultFiles() {
  const out = [];
  for (const dir of ["tasks", "stdlib_skills"]) {
    const full = path.join(ROOT, dir);
    for (const name of fs.readdirSync(full).sort()) {
      if (name.endsWith(".sk")) out.push(path.join(full, name));
    }
  }
  return out;
}

// Maps UTF-16 offsets of `line` to code-point offsets (a surrogate pair is one code point).
function codePointOffsets(line) {
  const map = new Array(line.length + 1);
  let cp = 0;
  for (let i = 0; i < line.length; i++) {
    map[i] = cp;
    const c = line.charCodeAt(i);
    if (c >= 0xd800 && c <= 0xdbff && i + 1 < line.length) {
      const d = line.charCodeAt(i + 1);
      if (d >= 0xdc00 && d <= 0xdfff) {
        map[++i] = cp;
      }
    }
    cp++;
  }
  map[line.length] = cp;
  return map;
}

async function main() {
  const { vsctm, oniguruma, version } = loadEngine();
  const wasm = fs.readFileSync(path.join(path.dirname(require.resolve("vscode-oniguruma")), "onig.wasm"));
  await oniguruma.loadWASM(wasm.buffer.slice(wasm.byteOffset, wasm.byteOffset + wasm.byteLength));
  const registry = new vsctm.Registry({
    onigLib: Promise.resolve({
      createOnigScanner: (patterns) => new oniguruma.OnigScanner(patterns),
      createOnigString: (s) => new oniguruma.OnigString(s),
    }),
    loadGrammar: async (scopeName) =>
      scopeName === "source.skilang"
        ? vsctm.parseRawGrammar(fs.readFileSync(GRAMMAR, "utf8"), GRAMMAR)
        : null,
  });
  const grammar = await registry.loadGrammar("source.skilang");
  if (!grammar) fail(`the grammar ${GRAMMAR} did not load`);

  const args = process.argv.slice(2);
  const files = [];
  for (const file of args.length ? args : defaultFiles()) {
    let text;
    try {
      text = fs.readFileSync(file, "utf8");
    } catch (err) {
      fail(`cannot read ${file}: ${err.code || err.message}`);
    }
    const tokens = [];
    let stack = vsctm.INITIAL;
    const lines = text.split(/\r\n|\n|\r/);
    if (lines.length && lines[lines.length - 1] === "") lines.pop();
    lines.forEach((line, n) => {
      const result = grammar.tokenizeLine(line, stack);
      stack = result.ruleStack;
      const cp = codePointOffsets(line);
      for (const t of result.tokens) {
        const start = cp[Math.min(t.startIndex, line.length)];
        const end = cp[Math.min(t.endIndex, line.length)];
        if (end > start) tokens.push({ line: n, start, end, scopes: t.scopes });
      }
    });
    files.push({ path: file, tokens });
  }
  process.stdout.write(
    JSON.stringify({ engine: `vscode-textmate ${version}`, grammar: GRAMMAR, files }) + "\n"
  );
}

main().catch((err) => fail(err && err.stack ? err.stack.split("\n")[0] : String(err)));
