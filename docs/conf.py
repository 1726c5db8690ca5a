# Sphinx configuration of the documentation: `make docs` builds docs/ to build/docs/html with
# every warning an error (-W), so a link to a missing page or heading fails the build.
project = "underact"
extensions = ["myst_parser"]
source_suffix = {".md": "markdown"}
root_doc = "index"
# the study outputs the results page is written from, and build output if one lands here
exclude_patterns = ["_build", "results"]
html_theme = "alabaster"

# Every heading gets an anchor, so [text](page.md#heading) resolves and a wrong one warns.
myst_heading_anchors = 6

