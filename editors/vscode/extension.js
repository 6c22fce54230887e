// Starts `skilang lsp` (configurable: skilang.server.command) for .sk files.
const vscode = require("vscode");
const { LanguageClient } = require("vscode-languageclient/node");

let client;

function activate(context) {
  const [command, ...args] = vscode.workspace
    .getConfiguration("skilang")
    .get("server.command", ["skilang", "lsp"]);
  const server = { command, args };
  client = new LanguageClient(
    "skilang",
    "skilang language server",
    { run: server, debug: server },
    { documentSelector: [{ scheme: "file", language: "skilang" }] }
  );
  context.subscriptions.push({ dispose: () => client && client.stop() });
  return client.start();
}

function deactivate() {
  return client ? client.stop() : undefined;
}

module.exports = { activate, deactivate };
