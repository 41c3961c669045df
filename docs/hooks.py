"""mkdocs hooks: the generated pages (``docs/gen_reference.py``) join the site at build time.

``on_files`` adds each generated page as a file of the build (nothing is written into
``docs/``); ``on_config`` lists the API pages in the nav under "API", in the order of the
public list, so a new public subpackage gets its page and its nav entry without an edit here.
"""

from __future__ import annotations

import pathlib
import sys

from mkdocs.structure.files import File

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import gen_reference  # noqa: E402

_PAGES: dict[str, str] = {}
API_NAV = "reference/api/"  # the nav entry the API pages replace
#: Files of the repository outside docs/ that pages show: site path -> repository path.
REPO_FILES = {"assets/scaling.png": "benchmarks/scaling.png"}


def _pages() -> dict[str, str]:
    if not _PAGES:
        _PAGES.update(gen_reference.pages())
    return _PAGES


def on_config(config, **kwargs):
    api = sorted(k for k in _pages() if k.startswith(API_NAV) and not k.endswith("index.md"))
    api = [API_NAV + "jaxne.md"] + [k for k in api if k != API_NAV + "jaxne.md"]
    entry = [{"Overview": API_NAV + "index.md"}] + [{k[len(API_NAV):-3]: k} for k in api]

    def walk(items):
        for i, item in enumerate(items):
            if isinstance(item, dict):
                for key, value in item.items():
                    if value == API_NAV:
                        item[key] = entry
                    elif isinstance(value, list):
                        walk(value)
            elif item == API_NAV:
                items[i] = {"API": entry}

    walk(config["nav"])
    return config


def on_files(files, config, **kwargs):
    for path, text in _pages().items():
        files.append(File.generated(config, path, content=text))
    for path, source in REPO_FILES.items():
        files.append(File.generated(config, path, abs_src_path=str(gen_reference.ROOT / source)))
    return files
