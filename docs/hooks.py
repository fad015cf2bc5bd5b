"""MkDocs hook: publish the committed reports/ and CHANGELOG.md with the documentation.

The reports are generated files (``arm3dof report``) and live at the repository root, so
they are added to the site as they are, under ``reports/``, rather than copied into
``docs/``; ``mkdocs build --strict`` then checks every link between them and the pages.
"""

from __future__ import annotations

from pathlib import Path

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[1]
#: files of reports/ that pages link to or show (the data files stay in the repository)
PUBLISHED = {".md", ".png", ".json", ".csv"}


def on_files(files: Files, config) -> Files:
    site = config["site_dir"]
    for path in sorted((ROOT / "reports").rglob("*")):
        if path.is_file() and path.suffix in PUBLISHED:
            files.append(File(str(path.relative_to(ROOT)), str(ROOT), site, config["use_directory_urls"]))
    files.append(File.generated(config, "changelog.md", abs_src_path=str(ROOT / "CHANGELOG.md")))
    return files
