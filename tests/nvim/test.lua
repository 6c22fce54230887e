-- Drives `skilang lsp` through Neovim's LSP client, as a user would: opens the task of the
-- plan (SKILANG_NVIM_PLAN, JSON written by tests/test_nvim_lsp.py), receives its diagnostics,
-- hovers a skill, goes to its definition (into the standard library, where Neovim jumps),
-- fixes the error with a buffer edit and receives the diagnostics of that version, and
-- completes on a new line inside the `learn` block. Writes what it saw to SKILANG_NVIM_OUT.
-- Lines are 0-based, columns are bytes (Neovim's own); the client converts them.

local here = vim.fn.fnamemodify(debug.getinfo(1, "S").source:sub(2), ":h")
local h = dofile(here .. "/harness.lua")

h.run(vim.env.SKILANG_NVIM_OUT, function()
  local plan = vim.fn.json_decode(table.concat(vim.fn.readfile(vim.env.SKILANG_NVIM_PLAN), "\n"))
  local out = { nvim = h.version() }
  vim.cmd("edit " .. vim.fn.fnameescape(plan.file))
  local bufnr = vim.api.nvim_get_current_buf()
  out.filetype = vim.bo[bufnr].filetype
  local client = h.client(bufnr, 30000)
  out.offset_encoding = client.offset_encoding
  local uri = vim.uri_from_bufnr(bufnr)

  local first = h.wait_published(uri, function(p)
    return #p.diagnostics > 0
  end, 60000)
  out.opened = { version = first.version, lsp = first.diagnostics, vim = h.vim_diagnostics(bufnr) }

  local hover = h.request(client, bufnr, "textDocument/hover", plan.hover.line, plan.hover.col)
  out.hover = hover and hover.contents or vim.NIL

  local where = h.request(client, bufnr, "textDocument/definition", plan.hover.line, plan.hover.col)
  out.definition = where or vim.NIL
  if where then
    local location = where[1] or where -- a Location or a list of them
    vim.lsp.util.jump_to_location(location, client.offset_encoding)
    local cursor = vim.api.nvim_win_get_cursor(0)
    out.jumped = { file = vim.api.nvim_buf_get_name(0), line = cursor[1] - 1, col = cursor[2] }
    vim.cmd("buffer " .. bufnr)
  end

  local fix = plan.fix
  local seen = #(h.published[uri] or {})
  vim.api.nvim_buf_set_text(bufnr, fix.line, fix.col, fix.line, fix.end_col, { fix.text })
  local tick = vim.api.nvim_buf_get_changedtick(bufnr)
  local fixed = h.wait_published(uri, function(p)
    return p.version == tick
  end, 60000, seen + 1)
  out.fixed = { version = fixed.version, tick = tick, lsp = fixed.diagnostics }

  local at = plan.complete
  vim.api.nvim_buf_set_lines(bufnr, at.line, at.line, true, { at.text })
  local items = h.request(
    client,
    bufnr,
    "textDocument/completion",
    at.line,
    #at.text,
    { context = { triggerKind = 1 } }
  )
  local labels = {}
  for _, item in ipairs((items and (items.items or items)) or {}) do
    table.insert(labels, { label = item.label, detail = item.detail })
  end
  out.completion = labels
  return out
end)
