"""Write generated documentation pages into a folder (shared by envpages and apipages)."""

from __future__ import annotations

from pathlib import Path


def sync_pages(outdir: str | Path, pages: dict[str, str]) -> list[Path]:
    """Make ``outdir`` hold exactly ``pages`` (file name -> text): files whose text is unchanged
    are left alone (no rebuild), other ``*.md`` files there are removed.  Returns the paths."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    want = {outdir / name: text for name, text in pages.items()}
    for old in outdir.glob("*.md"):
        if old not in want:
            old.unlink()
    for path, text in want.items():
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
    return sorted(want)
