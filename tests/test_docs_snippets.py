"""Every ```python block of README.md and docs/*.md runs as written.

Each block runs in a fresh namespace, in this process (the imports are shared, so the
blocks cost their own work only), from the repository's root, as a reader would paste it.
A block that is not Python is fenced as ``` (shell) or ```text; one that looks like Python
but is not fenced as such fails here, so that no snippet escapes the test."""

import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FENCE = re.compile(r"^```([\w+-]*)\n(.*?)^```", re.S | re.M)
PYTHON_START = re.compile(r"^(import |from \w[\w.]* import )", re.M)


def documents():
  docs = os.path.join(ROOT, "docs")
  names = sorted(f for f in os.listdir(docs) if f.endswith(".md"))
  return ["README.md"] + [os.path.join("docs", name) for name in names]


def blocks():
  """(document:line, language, code) of every fenced block."""
  found = []
  for document in documents():
    with open(os.path.join(ROOT, document)) as handle:
      text = handle.read()
    for match in FENCE.finditer(text):
      line = text.count("\n", 0, match.start()) + 1
      found.append((f"{document}:{line}", match.group(1), match.group(2)))
  return found


SNIPPETS = [
  pytest.param(where, code, id=where) for where, language, code in blocks() if language == "python"
]


def test_the_docs_hold_python_snippets():
  assert len(SNIPPETS) >= 4, "the fence pattern found too few ```python blocks"


def test_python_is_fenced_as_python():
  unmarked = [
    where for where, language, code in blocks() if not language and PYTHON_START.match(code)
  ]
  assert not unmarked, f"Python code fenced without ```python (so never run): {unmarked}"


@pytest.mark.parametrize(("where", "code"), SNIPPETS)
def test_snippet_runs_as_written(where, code, monkeypatch):
  monkeypatch.chdir(ROOT)  # snippets name shipped files by their path in the repository
  # A failure's traceback names the document and the fence's line.
  exec(compile(code, where, "exec"), {"__name__": "__snippet__"})
