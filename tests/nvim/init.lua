-- Neovim config for skilang task files: the `skilang` filetype for *.sk and the built-in LSP
-- client starting `skilang lsp` for it. Works with Neovim 0.7 (Debian 12's; `vim.lsp.start`
-- came in 0.8, so the client is started and attached by hand) and later versions.
--
--   nvim -u tests/nvim/init.lua tasks/peg_in_hole.sk
--
-- Environment (for the tests and benchmarks/lsp_bench.py; a user's config just writes the
-- values in): SKILANG_NVIM_CMD, the server command as a JSON list (default
-- ["skilang", "lsp"]); SKILANG_NVIM_DEBOUNCE_MS, how long Neovim gathers text changes before
-- it sends them (its default: 150 ms, skipped when the last send was longer ago).

local cmd = { "skilang", "lsp" }
if vim.env.SKILANG_NVIM_CMD and vim.env.SKILANG_NVIM_CMD ~= "" then
  cmd = vim.fn.json_decode(vim.env.SKILANG_NVIM_CMD)
end
local debounce = tonumber(vim.env.SKILANG_NVIM_DEBOUNCE_MS or "")

vim.cmd([[autocmd BufRead,BufNewFile *.sk setfiletype skilang]])

-- One server for every task file: it resolves `use` from each document's own path, so the
-- root folder (the first file's) only names the workspace.
local client_id = nil

local function attach(bufnr)
  if client_id == nil or vim.lsp.get_client_by_id(client_id) == nil then
    client_id = vim.lsp.start_client({
      name = "skilang",
      cmd = cmd,
      root_dir = vim.fn.fnamemodify(vim.api.nvim_buf_get_name(bufnr), ":p:h"),
      flags = { debounce_text_changes = debounce },
    })
  end
  if client_id then
    vim.lsp.buf_attach_client(bufnr, client_id)
  end
end

vim.api.nvim_create_autocmd("FileType", {
  pattern = "skilang",
  callback = function(args)
    attach(args.buf)
  end,
})
