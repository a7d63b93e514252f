"""The numbers in README.md and docs/ are those of the committed result files.

docs/generate.py writes every generated block from its files (docs/data/,
tests/reference/, benchmarks/results/); here it runs in --check mode, so an edited number
or a result file changed without rerunning the generator fails. The links between the
pages must resolve in the repository (a clone has nothing outside it).
"""
from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("docs_generate", ROOT / "docs" / "generate.py")
generate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(generate)

LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def test_generated_blocks_match_their_files() -> None:
    done = subprocess.run([sys.executable, str(ROOT / "docs" / "generate.py"), "--check"], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_every_generated_block_has_a_renderer_and_is_not_empty() -> None:
    blocks = {}
    for path in generate.documents():
        for match in generate.BLOCK.finditer(path.read_text()):
            blocks[(path.name, match.group("name"))] = match.group("body")
    assert blocks, "no generated blocks found"
    assert {name for _, name in blocks} <= set(generate.RENDERERS)
    assert [key for key, body in blocks.items() if not body.strip()] == []


def test_links_resolve_inside_the_repository() -> None:
    broken = []
    for path in generate.documents():
        for target in LINK.findall(path.read_text()):
            if "://" in target:
                continue
            if not (path.parent / target).exists():
                broken.append(f"{path.relative_to(ROOT)} -> {target}")
    assert broken == []


def test_nothing_points_outside_the_repository() -> None:
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    outside = [name for name in tracked if name.endswith((".md", ".py", ".toml"))
               and re.search(r"\.\./shared|/work/shared|NOTES\.md", (ROOT / name).read_text())]
    assert outside == [name for name in outside if name == "tests/test_docs.py"]
