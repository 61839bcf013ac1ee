"""mkdocs hook: the README becomes the site's index page, the benchmark results in
bench/results/*.md become pages under bench/ with an index (their PNGs beside them), and links
between them are pointed at the site's pages (the repository's other files at the
repository); the Markdown stays readable on the repository as written."""

from __future__ import annotations

import re
from pathlib import Path

from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "bench" / "results"
LINK = re.compile(r"\]\(([^)#:\s]+)(#[^)]*)?\)")


def on_files(files, config):
    names = sorted(p.name for p in RESULTS.glob("*.md"))
    for name in names:
        files.append(File.generated(config, f"bench/{name}", abs_src_path=str(RESULTS / name)))
    for image in sorted(RESULTS.glob("*.png")):  # the pictures the result pages show
        files.append(File.generated(config, f"bench/{image.name}", abs_src_path=str(image)))
    listing = "\n".join(f"- [{n[:-3]}]({n})" for n in names)
    index = "# Benchmark results\n\nWritten by `make bench` (`bench/*.py`), each dated and with "
    index += f"its machine named.\n\n{listing}\n"
    files.append(File.generated(config, "bench/index.md", content=index))
    readme = (ROOT / "README.md").read_text()
    files.append(File.generated(config, "index.md", content=readme))
    return files


def _target(path: str, page_uri: str, repo: str) -> str:
    """A link of a page (README at the root, docs pages in docs/) as the site resolves it."""
    at_root = page_uri == "index.md"
    rel = path if at_root else path.removeprefix("../") if path.startswith("../") else None
    if rel is None:  # a link between docs pages
        return path
    depth = "../" * page_uri.count("/")
    if rel.startswith("docs/"):
        return depth + rel.removeprefix("docs/")
    if rel.startswith("bench/results/") and rel.endswith(".md"):
        return f"{depth}bench/{rel.removeprefix('bench/results/')}"
    if rel.rstrip("/") == "bench/results":
        return f"{depth}bench/index.md"
    return f"{repo}/blob/main/{rel}"


def on_page_markdown(markdown, page, config, files):
    repo = config["repo_url"].rstrip("/")
    uri = page.file.src_uri
    return LINK.sub(lambda m: f"]({_target(m[1], uri, repo)}{m[2] or ''})", markdown)
