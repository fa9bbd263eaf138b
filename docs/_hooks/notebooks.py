"""mkdocs hook: each notebook of the docs (docs/*.ipynb) is also a page of the site.

The page is the notebook as stored: its Markdown cells as they are, its code in
Python blocks, what a cell printed in an "Output" block, HTML outputs (the result
tables) as HTML, and figures as PNG images inside the page (no file to fetch). The
notebook itself is copied beside it, for download.
"""

import json
from pathlib import Path

from mkdocs.structure.files import File

_FENCE = "```"


def _block(info, text):
    return f"{_FENCE}{info}\n{text.rstrip()}\n{_FENCE}"


def _output(o):
    if o["output_type"] == "stream":
        return _block(' text title="Output"', "".join(o["text"]))
    data = o.get("data", {})
    if "image/png" in data:
        return f'<p><img alt="a figure of the notebook" src="data:image/png;base64,{data["image/png"].strip()}"></p>'
    if "text/html" in data:
        return '<div class="notebook-output">\n' + "".join(data["text/html"]).strip() + "\n</div>"
    if "text/plain" in data:
        return _block(' text title="Output"', "".join(data["text/plain"]))
    return ""


def notebook_markdown(nb, name):
    """The Markdown page of the notebook nb (parsed JSON), stored as file `name`."""
    parts = []
    for k, cell in enumerate(nb["cells"]):
        source = "".join(cell["source"])
        if cell["cell_type"] == "markdown":
            parts.append(source)
            if k == 0:
                parts.append(f"[Download the notebook]({name}) to run it in Jupyter.")
        elif cell["cell_type"] == "code":
            parts.append(_block("python", source))
            parts += [_output(o) for o in cell.get("outputs", [])]
    return "\n\n".join(p for p in parts if p) + "\n"


def on_files(files, config):
    for f in list(files):
        if f.src_uri.endswith(".ipynb"):
            nb = json.loads(Path(f.abs_src_path).read_text(encoding="utf-8"))
            page = f.src_uri[: -len(".ipynb")] + ".md"
            files.append(File.generated(config, page, content=notebook_markdown(nb, Path(f.src_uri).name)))
    return files
