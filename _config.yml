title: "TREX, reproduced"
author: the trex developers
copyright: "2026"
only_build_toc_files: true
exclude_patterns: [".venv", "venv", ".pytest_cache", "notebooks", "runs", "tests", "README.md", "**/.*.running.ipynb", "_build"]
execute:
  execute_notebooks: "off"
html:
  use_repository_button: false
  use_issues_button: false
sphinx:
  extra_extensions: ["sphinx-mathjax-offline"]  # MathJax served from the book itself, not a CDN
  local_extensions:
    bokeh_js: _ext  # BokehJS served from the book itself, for the cluster browsers
    single_scripts: _ext  # each script once (sphinx-thebe registers its inline configuration twice)
  config:
    suppress_warnings: ["mystnb.unknown_mime_type"]
    html_show_copyright: false
    nb_merge_streams: true
    nb_render_markdown_format: myst  # a notebook's Markdown output may link pages ({doc}) and data ({download})
parse:
  myst_enable_extensions: ["dollarmath", "amsmath", "deflist", "colon_fence"]
