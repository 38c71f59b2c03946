"""Writes the generated reference pages into the site at build time (mkdocs-gen-files): the
pages themselves are made by harness/tools/reference.py, from the code they describe."""

import mkdocs_gen_files

from harness.tools.reference import PAGES

for path, page in PAGES.items():
    with mkdocs_gen_files.open(path, "w") as f:
        f.write(page())
