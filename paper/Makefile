# The manuscript, built from the committed results (nothing is computed here):
#   make -C paper            gfopt.pdf (latexmk + pdflatex + bibtex); fails on an
#                            unresolved reference or citation
#   make -C paper outputs    regenerate results/paper/ (tables, figures, numbers.tex)
#   make -C paper clean
# TeX packages: bash paper/install-deps.sh (Debian).

LATEXMK ?= latexmk
GFOPT   ?= gfopt
GENERATED := $(wildcard ../results/paper/*)

.PHONY: all outputs clean
.DELETE_ON_ERROR:

all: gfopt.pdf

gfopt.pdf: gfopt.tex refs.bib $(GENERATED)
	@test -f ../results/paper/numbers.tex || { echo "paper: results/paper/ is missing: run 'make -C paper outputs' (gfopt study paper)" >&2; exit 2; }
	$(LATEXMK) -pdf -bibtex -interaction=nonstopmode -halt-on-error -file-line-error gfopt.tex
	@if grep -i -n "undefined" gfopt.log >&2; then echo "paper: unresolved references or citations (above)" >&2; rm -f gfopt.pdf; exit 1; fi
	@if grep -n "didn't find a database entry\|^Warning--" gfopt.blg >&2; then echo "paper: bibliography problems (above)" >&2; rm -f gfopt.pdf; exit 1; fi
	@echo "paper: built gfopt.pdf"

outputs:
	cd .. && $(GFOPT) study paper

clean:
	$(LATEXMK) -C gfopt.tex
	rm -f gfopt.bbl gfopt.run.xml
