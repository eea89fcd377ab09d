"""MkDocs hooks: pages whose content comes from the code, so they cannot drift from it.

- ``cli.md``: the ``--help`` of ``chainstiff`` and of each subcommand, from the argparse parser.
- ``gallery.md``: the demo's figures, produced by ``chainstiff.demo`` during the build.
"""

from __future__ import annotations

import contextlib
import io
import tempfile
from pathlib import Path

from mkdocs.structure.files import File

_GALLERY_DIR = Path(tempfile.mkdtemp(prefix="chainstiff-gallery-"))
_FIGURES: list = []


def _help(argv: list) -> str:
    from chainstiff.cli import build_parser

    parser = build_parser()
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.suppress(SystemExit):
        parser.parse_args([*argv, "--help"])
    return buf.getvalue().rstrip()


def _cli_markdown() -> str:
    from chainstiff.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    parts = ["## chainstiff\n", "```text\n" + _help([]) + "\n```\n"]
    for name in sub.choices:
        parts.append(f"## chainstiff {name}\n")
        parts.append("```text\n" + _help([name]) + "\n```\n")
    return "\n".join(parts)


def on_files(files, config):
    import matplotlib

    matplotlib.use("Agg")
    from chainstiff import demo

    with contextlib.redirect_stdout(io.StringIO()):
        demo.run(out=str(_GALLERY_DIR))
    _FIGURES.clear()
    for png in sorted(_GALLERY_DIR.glob("*.png")):
        f = File(f"gallery/{png.name}", str(_GALLERY_DIR), config["site_dir"], config["use_directory_urls"])
        f.abs_src_path = str(png)
        files.append(f)
        _FIGURES.append(png.name)
    return files


def on_page_markdown(markdown, page, config, files):
    if "<!-- cli-help -->" in markdown:
        markdown = markdown.replace("<!-- cli-help -->", _cli_markdown())
    if "<!-- gallery -->" in markdown:
        items = [f"### {name[:-4]}\n\n![{name[:-4]}](gallery/{name})\n" for name in _FIGURES]
        markdown = markdown.replace("<!-- gallery -->", "\n".join(items))
    return markdown
