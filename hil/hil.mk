# make fragment included by the top-level Makefile (owner: see docs/architecture.md)
