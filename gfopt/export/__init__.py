"""Exporters: tables of layouts (text, CSV, Markdown, LaTeX), figures, and the C header."""
