-- Shared by test.lua and bench.lua: records every publishDiagnostics Neovim's client handles
-- (with the document version and the arrival time), waits on them, sends position requests
-- from the cursor as Neovim's own commands do, and writes the results as JSON.

local M = {}

--- uri -> list of { version = n|nil, ns = hrtime on arrival, diagnostics = {...} }
M.published = {}

local default = vim.lsp.handlers["textDocument/publishDiagnostics"]
vim.lsp.handlers["textDocument/publishDiagnostics"] = function(err, result, ctx, config)
  local ns = vim.loop.hrtime()
  default(err, result, ctx, config)
  local list = M.published[result.uri] or {}
  local version = result.version
  if version == vim.NIL then
    version = nil
  end
  table.insert(list, { version = version, ns = ns, diagnostics = result.diagnostics })
  M.published[result.uri] = list
end

--- The initialised skilang client attached to `bufnr` (waits up to `timeout` ms).
function M.client(bufnr, timeout)
  local found = nil
  -- vim.lsp.get_clients came in 0.10, which deprecates buf_get_clients
  local get = vim.lsp.get_clients and function(b)
    return vim.lsp.get_clients({ bufnr = b })
  end or vim.lsp.buf_get_clients
  vim.wait(timeout, function()
    for _, c in pairs(get(bufnr)) do
      if c.name == "skilang" and c.initialized then
        found = c
        return true
      end
    end
    return false
  end, 5)
  assert(found, "no skilang client attached to the buffer within " .. timeout .. " ms")
  return found
end

--- The first publication for `uri` from index `from` on that satisfies `pred` (waits).
function M.wait_published(uri, pred, timeout, from)
  local hit = nil
  vim.wait(timeout, function()
    local list = M.published[uri] or {}
    for i = from or 1, #list do
      if pred(list[i]) then
        hit = list[i]
        return true
      end
    end
    return false
  end, 1)
  assert(hit, "no matching publishDiagnostics for " .. uri .. " within " .. timeout .. " ms")
  return hit
end

--- The diagnostics as Neovim holds them (0-based lines, byte columns).
function M.vim_diagnostics(bufnr)
  local out = {}
  for _, d in ipairs(vim.diagnostic.get(bufnr)) do
    table.insert(out, {
      lnum = d.lnum,
      col = d.col,
      end_lnum = d.end_lnum,
      end_col = d.end_col,
      message = d.message,
      code = d.code,
      severity = d.severity,
    })
  end
  return out
end

--- Puts the cursor on `line` (0-based), byte `col`, and sends `method` with the position
--- Neovim computes from it (in the client's offset encoding); the client's result.
function M.request(client, bufnr, method, line, col, extra)
  vim.api.nvim_win_set_cursor(0, { line + 1, col })
  local params = vim.lsp.util.make_position_params()
  for k, v in pairs(extra or {}) do
    params[k] = v
  end
  local replies, err = vim.lsp.buf_request_sync(bufnr, method, params, 30000)
  assert(replies, method .. ": " .. tostring(err))
  local reply = replies[client.id]
  assert(reply, method .. ": no reply from the skilang client")
  assert(reply.err == nil, method .. ": " .. vim.inspect(reply.err))
  return reply.result, params
end

--- Runs `body` (which returns a table), writes its result (or the error) to `path` as JSON
--- and quits Neovim in either case.
function M.run(path, body)
  local ok, result = xpcall(body, debug.traceback)
  if not ok then
    result = { error = tostring(result) }
  end
  vim.fn.writefile({ vim.fn.json_encode(result) }, path)
  vim.cmd("qall!")
end

function M.version()
  local v = vim.version()
  return string.format("%d.%d.%d", v.major, v.minor, v.patch)
end

return M
