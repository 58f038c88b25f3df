# Jupyter Book 1.x configuration (Sphinx underneath). Build with:
#   jupyter-book build -W -n --keep-going .
title: "Shape control of elastic rods with an offline ASAP model"
author: "The asap authors"
copyright: "2026"
logo: ""

# Only the files listed in _toc.yml are pages of the book.
only_build_toc_files: true
exclude_patterns:
  - _build
  - .venv
  - venv
  - README.md
  - "**/README.md"
  - benchmarks
  - tests
  - asap
  - "*.egg-info"
  - .ci
  - .git
  - .jupyter_cache
  - .hypothesis
  - .pytest_cache
  - "**.ipynb_checkpoints"

# Every notebook is run from scratch on every build; a cell error fails the build.
execute:
  execute_notebooks: force
  timeout: 600            # seconds per cell
  allow_errors: false     # cells that must raise are tagged `raises-exception`
  raise_on_error: true
  run_in_temp: false      # notebooks run in notebooks/, next to the package
  stderr_output: show

parse:
  myst_enable_extensions:
    - amsmath             # \begin{align} ... blocks
    - colon_fence
    - deflist             # term / : definition lists
    - dollarmath          # $...$ and $$ ... $$ (label)
    - substitution

bibtex_bibfiles:
  - book/references.bib

html:
  use_repository_button: false
  use_edit_page_button: false
  use_multitoc_numbering: true
  home_page_in_navbar: true
  extra_footer: ""
  comments:
    hypothesis: false
    utterances: false

# The book is read offline: no Binder, JupyterHub, Colab or live-code buttons.
launch_buttons:
  notebook_interface: classic
  binderhub_url: ""
  jupyterhub_url: ""
  colab_url: ""
  deepnote_url: ""
  thebe: false

latex:
  latex_engine: xelatex

sphinx:
  # the API reference chapter (book/api*.md) is generated from the docstrings; napoleon reads
  # their numpydoc sections
  extra_extensions:
    - sphinx.ext.autodoc
    - sphinx.ext.autosummary
    - sphinx.ext.napoleon
  local_extensions:
    mathjax_offline: book/_ext
    widgets_offline: book/_ext
    bibstyle_authoryear: book/_ext
    asap_api: book/_ext
  config:
    # book/_static/asap.css: the size of code in the column, and the tables of asapbook.report
    html_static_path: [book/_static]
    html_css_files: [asap.css]
    # bibliography labels in the author-year form of the citations (book/_ext/bibstyle_authoryear.py)
    bibtex_default_style: authoryear
    autodoc_member_order: bysource
    autodoc_typehints: description
    autodoc_typehints_description_target: documented_params
    autosummary_generate: false
    napoleon_google_docstring: false
    napoleon_numpy_docstring: true
    napoleon_use_rtype: false
    # the docstrings' type phrases: words of numpydoc, not classes to link to
    napoleon_preprocess_types: true
    napoleon_type_aliases:
      array_like: ":emphasis:`array_like`"
      sequence: ":emphasis:`sequence`"
      sequences: ":emphasis:`sequences`"
      callable: ":emphasis:`callable`"
      mapping: ":emphasis:`mapping`"
      iterable: ":emphasis:`iterable`"
    # NumPy, SciPy and matplotlib are not documented in the book, and it is read offline (no
    # intersphinx): their names in signatures and types are not links
    nitpick_ignore_regex:
      - [py:.*, "\\(?(numpy|np|scipy|matplotlib|ipywidgets|pathlib|collections)\\..*"]
      - [py:class, "(ArrayLike|NDArray|FuncAnimation)"]
    # MathJax 3.2.2 is copied into _build/html/_mathjax by book/_ext/mathjax_offline.py.
    # Sphinx prefixes a relative path with _static/, hence the leading "../".
    mathjax_path: ../_mathjax/tex-chtml.js
    # The widget scripts (RequireJS 2.3.6, @jupyter-widgets/html-manager 1.0.6, vendored in
    # book/_vendor/) are copied into _build/html/_widgets by book/_ext/widgets_offline.py;
    # the same "../" as above. config.js places the widget modules (and their icon fonts)
    # in _widgets/. The CDN attribute is rewritten on every page to its relative URL of
    # _widgets/, so a widget library that is not in the bundle is never fetched from a network.
    nb_ipywidgets_js:
      ../_widgets/require.js: {}
      ../_widgets/config.js: {}
      ../_widgets/embed-amd.js:
        data-jupyter-widgets-cdn: ../_widgets/
    nb_execution_raise_on_error: true
    nb_execution_show_tb: true
    bibtex_reference_style: author_year
    numfig: true
    math_numfig: true
    html_show_copyright: false
