# The documentation site: `mkdocs build --strict` (CI) or `mkdocs serve` (preview at http://127.0.0.1:8000).
# No `nav:` on purpose: every page in docs/ is included (index first, the rest by file name), so a new
# page needs no edit here. Add a `nav:` only if the order must be chosen by hand.
site_name: dualstage
site_description: Constraint-enforcing motion splitting for dual-stage precision machines (ECG, Kalabic et al., ACC 2017)
docs_dir: docs
site_dir: site
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
validation:
  links:
    not_found: warn        # a broken link between pages fails `--strict`
    anchors: warn
    absolute_links: warn
