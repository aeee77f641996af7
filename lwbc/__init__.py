"""lwbc: language-directed humanoid whole-body control (a LangWBC implementation)."""

__version__ = "0.1.0"
