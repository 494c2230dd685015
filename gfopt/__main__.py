"""``python -m gfopt`` runs the command line."""

from gfopt.cli import main

main()
