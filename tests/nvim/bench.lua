-- benchmarks/lsp_bench.py --client nvim: types SKILANG_NVIM_KEYS characters, one at a time,
-- at the end of the first line of SKILANG_NVIM_FILE (never saved) and times each from the
-- buffer edit to the arrival of the diagnostics published for that buffer version. Writes
-- { nvim, latencies_ms, versioned } to SKILANG_NVIM_OUT.

local here = vim.fn.fnamemodify(debug.getinfo(1, "S").source:sub(2), ":h")
local h = dofile(here .. "/harness.lua")

h.run(vim.env.SKILANG_NVIM_OUT, function()
  vim.cmd("edit " .. vim.fn.fnameescape(vim.env.SKILANG_NVIM_FILE))
  local bufnr = vim.api.nvim_get_current_buf()
  h.client(bufnr, 30000)
  local uri = vim.uri_from_bufnr(bufnr)
  h.wait_published(uri, function()
    return true
  end, 60000)
  local keys = tonumber(vim.env.SKILANG_NVIM_KEYS)
  local col = #vim.api.nvim_buf_get_lines(bufnr, 0, 1, true)[1]
  local latencies, versioned = {}, true
  for _ = 1, keys do
    local seen = #h.published[uri]
    local start = vim.loop.hrtime()
    vim.api.nvim_buf_set_text(bufnr, 0, col, 0, col, { "x" })
    col = col + 1
    local tick = vim.api.nvim_buf_get_changedtick(bufnr)
    local got = h.wait_published(uri, function(p)
      return p.version == nil or p.version == tick
    end, 30000, seen + 1)
    versioned = versioned and got.version == tick
    table.insert(latencies, (got.ns - start) / 1e6)
  end
  return { nvim = h.version(), latencies_ms = latencies, versioned = versioned }
end)
